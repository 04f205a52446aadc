#!/usr/bin/env bash
# Runs aam-track over many video files on several machines with GNU parallel
# (Debian: parallel, rsync, openssh-client here; aam-track, rsync and an
# sshd on every host). Each job copies its input and the model to a fresh
# directory on a host, runs `aam-track --out-dir .` there (so NAME.json
# appears only once the input ended cleanly), brings NAME.json back into
# OUT_DIR and removes the remote directory.
#
#   batch_parallel.sh --model MODEL --out-dir DIR (--sshlogin LOGIN ... |
#                     --sshloginfile FILE) [--ssh CMD] [--aam-track PATH]
#                     [--resume] [-o AAM-TRACK-WORD]... INPUT...
#
#   --sshlogin LOGIN   a host as GNU parallel spells it ([N/]user@host, ':' =
#                      this machine without ssh); repeatable
#   --sshloginfile F   one such login a line
#   --ssh CMD          the ssh command, e.g. "ssh -p 2222 -i key"
#   --aam-track PATH   aam-track on the hosts (default: aam-track in PATH)
#   --resume           skip inputs whose DIR/NAME.json exists (a returned
#                      file is always complete: the remote run writes it
#                      only at a clean end and rsync renames it into place)
#   -o WORD            one more word of aam-track options, repeatable
#                      (e.g. -o --max-objects -o 2)
# NAME is the input's file name without extension (aam-track's rule), so
# two inputs with one file name are refused. Exit status: 0 when every job
# succeeded, else 1 (GNU parallel's failure count is printed).
set -euo pipefail

die() { echo "batch_parallel: error: $*" >&2; exit 1; }

MODEL="" OUT_DIR="" SSH_CMD="" AAM_TRACK_REMOTE="aam-track" RESUME=0
LOGINS=() TRACK_OPTS=() INPUTS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --model) MODEL="${2:?--model needs a value}"; shift 2 ;;
    --out-dir) OUT_DIR="${2:?--out-dir needs a value}"; shift 2 ;;
    --sshlogin) LOGINS+=(--sshlogin "${2:?--sshlogin needs a value}"); shift 2 ;;
    --sshloginfile) LOGINS+=(--sshloginfile "${2:?--sshloginfile needs a value}"); shift 2 ;;
    --ssh) SSH_CMD="${2:?--ssh needs a value}"; shift 2 ;;
    --aam-track) AAM_TRACK_REMOTE="${2:?--aam-track needs a value}"; shift 2 ;;
    --resume) RESUME=1; shift ;;
    -o) TRACK_OPTS+=("${2:?-o needs a value}"); shift 2 ;;
    -h|--help) sed -n '2,26p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) die "unknown option $1" ;;
    *) INPUTS+=("$1"); shift ;;
  esac
done
[ -n "$MODEL" ] || die "--model is required"
[ -f "$MODEL" ] || die "model file '$MODEL' not found (the model is sent to the hosts as a file: give its path, e.g. models/face.aam for the shipped face model)"
[ -n "$OUT_DIR" ] || die "--out-dir is required"
[ ${#LOGINS[@]} -gt 0 ] || die "no host: give --sshlogin or --sshloginfile"
[ ${#INPUTS[@]} -gt 0 ] || die "no INPUT given"
command -v parallel >/dev/null || die "GNU parallel is not installed (Debian package parallel)"
command -v rsync >/dev/null || die "rsync is not installed (parallel's --transferfile needs it)"
mkdir -p "$OUT_DIR"

# Absolute paths with "/./" before the file name: parallel transfers
# /abs/dir/./x.mp4 to x.mp4 in the job's remote directory.
abs_dot() { local d; d="$(cd "$(dirname "$1")" && pwd)"; echo "$d/./$(basename "$1")"; }
MODEL_T="$(abs_dot "$MODEL")"
declare -A SEEN=()
JOBS=()
for in in "${INPUTS[@]}"; do
  [ -f "$in" ] || die "input '$in' is not a file (only files can be transferred)"
  base="$(basename "$in")"; name="${base%.*}"; [ -n "$name" ] || name="$base"
  [ -z "${SEEN[$name]:-}" ] || die "inputs '${SEEN[$name]}' and '$in' would both write '$OUT_DIR/$name.json'"
  SEEN[$name]="$in"
  if [ "$RESUME" = 1 ] && [ -f "$OUT_DIR/$name.json" ]; then
    echo "batch_parallel: SKIPPED $in: complete output '$OUT_DIR/$name.json' exists" >&2
    continue
  fi
  JOBS+=("$(abs_dot "$in")")
done
[ ${#JOBS[@]} -gt 0 ] || { echo "batch_parallel: nothing to do" >&2; exit 0; }

SSH_ARGS=()
[ -z "$SSH_CMD" ] || SSH_ARGS=(--ssh "$SSH_CMD")
# The remote command line, each word quoted for the remote shell; parallel
# quotes what replaces {/} (the input's file name) itself.
printf -v CMD '%q ' "$AAM_TRACK_REMOTE" --model "$(basename "$MODEL")" --out-dir . \
  "${TRACK_OPTS[@]+"${TRACK_OPTS[@]}"}" --
cd "$OUT_DIR"
# rsync >= 3.2.4 (Debian 12 has 3.2.7) quotes remote names itself, and
# parallel quotes them too: --return of a name with a space then fails.
# This restores the splitting parallel expects.
export RSYNC_OLD_ARGS=1
status=0
parallel --will-cite --halt never "${LOGINS[@]}" "${SSH_ARGS[@]+"${SSH_ARGS[@]}"}" \
  --workdir ... --transferfile "$MODEL_T" --transferfile {} --return {/.}.json --cleanup \
  "$CMD {/}" ::: "${JOBS[@]}" || status=$?
if [ "$status" -ne 0 ]; then
  echo "batch_parallel: $status job(s) failed (GNU parallel's exit status $status)" >&2
  exit 1
fi
echo "batch_parallel: ${#JOBS[@]} input(s) done, outputs in $OUT_DIR" >&2
