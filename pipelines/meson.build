# Installed into <datadir>/aamtrack/pipelines with the README and the Python
# example. installed_layout.sh tells common.sh, relative to its own
# directory, where the installed plugin and models are.
pipelines_install_dir = aam_data_install_dir / 'pipelines'
install_data(
  'README.md', 'common.sh',
  install_dir : pipelines_install_dir)
install_data(
  'annotate_mp4.sh', 'detector.sh', 'file.sh', 'make_synth_video.sh',
  'sequence.sh', 'throughput.sh', 'webcam.sh', 'read_fits.py', 'batch_parallel.sh',
  'capture.sh',
  install_dir : pipelines_install_dir,
  install_mode : 'rwxr-xr-x')

# From <prefix>/<datadir>/aamtrack/pipelines back up to the prefix.
to_prefix = up_to_prefix['pipelines']
layout_conf = configuration_data()
if aam_data_install_dir.startswith('/') or plugins_install_dir.startswith('/')
  layout_conf.set('PLUGIN_DIR', plugins_install_dir.startswith('/') ? plugins_install_dir : prefix / plugins_install_dir)
else
  layout_conf.set('PLUGIN_DIR', '$AAM_PIPELINES_DIR/' + to_prefix / plugins_install_dir)
endif
configure_file(input : 'installed_layout.sh.in', output : 'installed_layout.sh',
  configuration : layout_conf,
  install_dir : pipelines_install_dir)

