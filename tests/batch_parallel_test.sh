#!/usr/bin/env bash
# pipelines/batch_parallel.sh over ssh, against this machine only: a private
# sshd (its own config, host key and authorized_keys, on a free high port)
# serves as the remote host; GNU parallel transfers the inputs and the model,
# runs aam-track there and returns the JSON files, which must be identical to
# local runs, with the remote directories cleaned up.
# Env (set by meson): AAM_TRACK, AAM_SYNTH, AAM_BUILD, AAM_PIPELINES_DIR.
# Exit 77 (skipped) only when sshd cannot be started here.
set -euo pipefail

: "${AAM_TRACK:?}" "${AAM_SYNTH:?}" "${AAM_BUILD:?}" "${AAM_PIPELINES_DIR:?}"
skip() { echo "SKIP: $*" >&2; exit 77; }
fail() { echo "FAIL: $*" >&2; exit 1; }

for tool in parallel rsync ssh ssh-keygen; do
  command -v "$tool" >/dev/null || fail "$tool is not installed (tools/setup-deps.sh installs it)"
done
SSHD=/usr/sbin/sshd
[ -x "$SSHD" ] || fail "$SSHD is not installed (openssh-server; tools/setup-deps.sh installs it)"

T="$(mktemp -d /tmp/aam-batch-parallel.XXXXXX)"
SSHD_PID=""
cleanup() {
  [ -z "$SSHD_PID" ] || kill "$SSHD_PID" 2>/dev/null || true
  rm -rf "$T"
}
trap cleanup EXIT

# --- inputs: three short H.264 videos of the synthetic sequence ---------
t0=$(date +%s); "$AAM_SYNTH" --out "$T/synth" --frames 24 >/dev/null
"$AAM_BUILD" --out "$T/model.aam" "$T/synth/train" >/dev/null 2>&1 || fail "aam-build failed"
mkdir -p "$T/in" "$T/local"
for k in 0 1 2; do
  "$AAM_PIPELINES_DIR/make_synth_video.sh" "$T/synth/sequence/frame_%05d.png" \
    "$T/in/clip $k.mp4" "$((k * 4))" >/dev/null 2>&1 || fail "make_synth_video.sh failed"
  "$AAM_TRACK" --model "$T/model.aam" --out "$T/local/clip $k.json" "$T/in/clip $k.mp4" \
    2>/dev/null || fail "local aam-track run on clip $k failed"
  [ -s "$T/local/clip $k.json" ] || fail "local run gave an empty file"
done

# --- a private sshd on a free high port -----------------------------------
ssh-keygen -q -t ed25519 -N '' -f "$T/host_key" || fail "ssh-keygen failed"
ssh-keygen -q -t ed25519 -N '' -f "$T/user_key" || fail "ssh-keygen failed"
cp "$T/user_key.pub" "$T/authorized_keys"
# Privilege separation needs this directory when sshd runs as root.
[ "$(id -u)" -ne 0 ] || mkdir -p /run/sshd
free_port() {
  python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}
started=0
for attempt in 1 2 3 4 5; do
  PORT="$(free_port)"
  cat > "$T/sshd_config" <<EOF
Port $PORT
ListenAddress 127.0.0.1
HostKey $T/host_key
AuthorizedKeysFile $T/authorized_keys
PidFile $T/sshd.pid
StrictModes no
UsePAM no
PasswordAuthentication no
KbdInteractiveAuthentication no
PubkeyAuthentication yes
PermitRootLogin prohibit-password
AllowUsers $(id -un)
EOF
  "$SSHD" -D -e -f "$T/sshd_config" 2> "$T/sshd.log" &
  SSHD_PID=$!
  for _ in $(seq 50); do
    if ! kill -0 "$SSHD_PID" 2>/dev/null; then break; fi
    if ssh -p "$PORT" -i "$T/user_key" -o StrictHostKeyChecking=no \
         -o UserKnownHostsFile=/dev/null -o BatchMode=yes -o LogLevel=ERROR \
         "$(id -un)@127.0.0.1" true 2>/dev/null; then
      started=1; break
    fi
    sleep 0.1
  done
  [ "$started" = 1 ] && break
  kill "$SSHD_PID" 2>/dev/null || true
  wait "$SSHD_PID" 2>/dev/null || true
  SSHD_PID=""
done
if [ "$started" != 1 ]; then
  cat "$T/sshd.log" >&2 || true
  skip "a private sshd could not be started on 127.0.0.1 (see its log above)"
fi
echo "sshd on port $PORT (set-up took $(( $(date +%s) - t0 )) s)" >&2

SSH="ssh -p $PORT -i $T/user_key -o StrictHostKeyChecking=no -o UserKnownHostsFile=/dev/null -o BatchMode=yes -o LogLevel=ERROR"
LOGIN="2/$(id -un)@127.0.0.1"
REMOTE_TMP="$(eval echo "~$(id -un)")/.parallel/tmp"
# Job directories only: GNU parallel also keeps a per-host cache there
# (sshlogin/HOST/linelen, setpgrp_func), made on the first remote run of a
# fresh machine, which --cleanup rightly keeps.
jobs_in() { { ls -A "$1" 2>/dev/null || true; } | grep -vx sshlogin || true; }
before="$(jobs_in "$REMOTE_TMP" | wc -l)"

# --- the recipe: all three inputs over ssh ----------------------------------
"$AAM_PIPELINES_DIR/batch_parallel.sh" --model "$T/model.aam" --out-dir "$T/remote" \
  --sshlogin "$LOGIN" --ssh "$SSH" --aam-track "$AAM_TRACK" "$T/in/"*.mp4 \
  2> "$T/parallel.log" || { cat "$T/parallel.log" >&2; fail "batch_parallel.sh failed"; }
for k in 0 1 2; do
  [ -f "$T/remote/clip $k.json" ] || { cat "$T/parallel.log" >&2; fail "clip $k.json was not returned"; }
  cmp "$T/local/clip $k.json" "$T/remote/clip $k.json" ||
    fail "clip $k.json over ssh differs from the local run"
done
# --cleanup: the remote job directories are gone.
after="$(jobs_in "$REMOTE_TMP" | wc -l)"
[ "$after" -le "$before" ] || fail "remote job directories left in $REMOTE_TMP: $(jobs_in "$REMOTE_TMP")"

# --- --resume skips what was returned; a failing job fails the run --------
touch -d '2000-01-01' "$T/remote/clip 0.json"
printf 'not a video' > "$T/in/broken.mp4"
if "$AAM_PIPELINES_DIR/batch_parallel.sh" --model "$T/model.aam" --out-dir "$T/remote" \
     --sshlogin "$LOGIN" --ssh "$SSH" --aam-track "$AAM_TRACK" --resume "$T/in/"*.mp4 \
     2> "$T/resume.log"; then
  cat "$T/resume.log" >&2; fail "a broken input did not fail the run"
fi
grep -q "SKIPPED $T/in/clip 0.mp4" "$T/resume.log" || { cat "$T/resume.log" >&2; fail "--resume did not skip clip 0"; }
[ "$(stat -c %Y "$T/remote/clip 0.json")" = "$(date -d 2000-01-01 +%s)" ] || fail "--resume rewrote clip 0.json"
[ ! -e "$T/remote/broken.json" ] || fail "a failed input has an output"
grep -q "1 job(s) failed" "$T/resume.log" || { cat "$T/resume.log" >&2; fail "the failure count is not reported"; }
echo "PASS: 3 inputs over ssh (port $PORT) equal the local runs; --resume and a failure checked" >&2
