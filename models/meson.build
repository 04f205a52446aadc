# The shipped models: aamtrack model=NAME and the tools' --model NAME find
# NAME.aam here when run from the build tree, and in
# <datadir>/aamtrack/models once installed (aam::ResolveModelPath).
install_data('face.aam', 'README.md', install_dir : aam_data_install_dir / 'models')
