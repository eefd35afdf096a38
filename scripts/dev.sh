#!/usr/bin/env bash
# One entry point for a fresh machine: installs what the project needs, then
#   scripts/dev.sh serve  [serve options]  starts the study server with a demo study
#   scripts/dev.sh test   [pytest options] runs the whole test suite
#   scripts/dev.sh armsim [server options] installs and runs the simulated arm (franky-sim)
#   scripts/dev.sh setup                   only installs (and draws the preference clips)
set -euo pipefail
cd "$(dirname "$0")/.."

mode="${1:-}"
[ -n "$mode" ] && shift || true
case "$mode" in
  serve|test|setup|armsim) ;;
  *) echo "usage: scripts/dev.sh serve|test|setup|armsim [options]" >&2; exit 2 ;;
esac

# Debian packages: EGL/Mesa for MuJoCo's off-screen renderer, libGL for robosuite's
# opencv import, Chromium for the browser tests, PostgreSQL for the server suite's second
# database (the tests start their own throwaway cluster; nothing runs as a service) and
# iproute2 for the private network namespace the Ray tests run in.
apt_pkgs=(libegl1 libgl1 libgles2 libegl-mesa0 libgl1-mesa-dri libglib2.0-0 fonts-dejavu-core)
[ "$mode" = test ] && apt_pkgs+=(chromium postgresql iproute2)
missing=()
for p in "${apt_pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null || PY=python3
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.dualguide-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/pip install -q --upgrade pip
  .venv/bin/pip install -q -e ".[test]"
  touch "$stamp"
fi

# The simulated arm (tests of Reaching-Real / Placing-Real, demos without a robot) runs
# in a virtual environment of its own: franky-sim needs numpy 2 and pinocchio, the
# project is held at numpy 1.26 (robosuite). Pinned by sim/real/armsim-constraints.txt.
armsim_stamp=.venv-armsim/.dualguide-installed
constraints=sim/real/armsim-constraints.txt
if [ "$mode" = test ] || [ "$mode" = armsim ]; then
  if [ ! -x .venv-armsim/bin/python ]; then
    "$PY" -m venv .venv-armsim
  fi
  if [ ! -f "$armsim_stamp" ] || [ "$constraints" -nt "$armsim_stamp" ]; then
    .venv-armsim/bin/pip install -q --upgrade pip
    .venv-armsim/bin/pip install -q -c "$constraints" franky-sim mujoco pin numpy pillow
    touch "$armsim_stamp"
  fi
fi

export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
# The preference clips of every simulated task, drawn into the machine's clip cache once
# (about 3 minutes on 2 cores; a core per task), so that a preference study made on a
# fresh machine shows its clips at once; the server draws any that go missing later in
# the background (app.workers.prepare_clips). Not for the test suite, which draws its own.
clips_stamp=.venv/.dualguide-clips-drawn
if [ "$mode" = serve ] || [ "$mode" = setup ]; then
  if [ ! -f "$clips_stamp" ] || [ pyproject.toml -nt "$clips_stamp" ]; then
    echo "drawing the preference clips of every simulated task (once per machine)"
    .venv/bin/dualguide prepare-clips --all
    touch "$clips_stamp"
  fi
fi

case "$mode" in
  setup) ;;
  serve) exec .venv/bin/dualguide serve --demo "$@" ;;
  armsim) exec .venv/bin/dualguide armsim "$@" ;;
  test)
    set +e
    # the 25 slowest tests close the report, so a slow one is seen in CI
    .venv/bin/python -m pytest --durations=25 "$@"
    rc=$?
    # pytest's exit 5 means no test ran: that is a failure here.
    [ $rc -eq 5 ] && echo "no tests ran" >&2 && exit 1
    exit $rc
    ;;
esac
