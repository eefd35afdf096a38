#!/usr/bin/env bash
# The package as a lab installs it: the wheel built from this checkout, installed with its
# dependencies into a fresh virtual environment outside the checkout (from the package
# sources pip is configured with, as the README's set-up), then run from a folder that is
# not the checkout: --version, doctor, serve --demo up to the login page, one scripted
# participant from instructions to thanks, the export, the shipped preference pool and a
# tiny simulate. Any failure fails (exit status non-zero). CI runs it (.ci/run).
#   scripts/wheel_check.sh [--keep]   (--keep: leave the temporary folder for a look)
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)
keep="${1:-}"
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null || PY=python3

work=$(mktemp -d "${TMPDIR:-/tmp}/dualguide-wheel.XXXXXX")
server_pid=""
stop_server() {  # the server and its workers (its own process group), 10 s to finish
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM -- "-$server_pid" 2>/dev/null || true
    for _ in $(seq 100); do kill -0 "$server_pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL -- "-$server_pid" 2>/dev/null || true
  fi
  server_pid=""
}
cleanup() {
  stop_server
  if [ "$keep" = --keep ]; then echo "wheel check: left $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT
start=$SECONDS
step() { echo "wheel check [$((SECONDS - start)) s]: $*"; }
fail() { echo "wheel check FAILED: $*" >&2; exit 1; }

# The packages come from the sources pip is configured with (as for the README's set-up),
# kept in a wheelhouse of their own: pip's HTTP cache stores nothing where a proxy strips
# the caching headers, and without it every run would fetch and resolve ~120 packages
# again. The wheelhouse is keyed by the build and run requirements of pyproject.toml
# (and the Python version); a changed list fills a new one, DUALGUIDE_WHEELHOUSE_REFRESH=1
# fills it afresh. Building and installing then read only the wheelhouse (pip --no-index).
cache="${DUALGUIDE_WHEELHOUSE_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/dualguide-wheelhouse}"
"$PY" -m venv "$work/venv"
venv="$work/venv/bin"
"$PY" - "$work/requirements.txt" "$work/build-requirements.txt" >"$work/key" <<'EOF2'
import hashlib, sys, tomllib
meta = tomllib.load(open("pyproject.toml", "rb"))
run, build = meta["project"]["dependencies"], meta["build-system"]["requires"]
open(sys.argv[1], "w").write("\n".join(run) + "\n")
open(sys.argv[2], "w").write("\n".join(build) + "\n")
text = "\n".join([sys.version.split()[0], *build, "--", *run])
print(hashlib.sha256(text.encode()).hexdigest()[:16])
EOF2
wheelhouse="$cache/$(cat "$work/key")"
if [ ! -f "$wheelhouse/.complete" ] || [ "${DUALGUIDE_WHEELHOUSE_REFRESH:-0}" = 1 ]; then
  step "filling the wheelhouse $wheelhouse (pip wheel)"
  rm -rf "$wheelhouse" && mkdir -p "$wheelhouse"
  for reqs in build-requirements requirements; do
    "$venv/pip" wheel -q -w "$wheelhouse" -r "$work/$reqs.txt" >"$work/download.log" 2>&1 \
      || { cat "$work/download.log"; fail "pip wheel (the wheelhouse)"; }
  done
  touch "$wheelhouse/.complete"
  find "$cache" -mindepth 1 -maxdepth 1 ! -path "$wheelhouse" -exec rm -rf {} +
fi
offline=(--no-index --find-links "$wheelhouse")

# The build runs on a copy of the working tree (tracked and new files, not ignored ones),
# so the checkout gets no build/ folder; the wheel records the checkout's commit.
step "building the wheel"
mkdir "$work/src" "$work/dist" "$work/run"
git ls-files -z -co --exclude-standard \
  | tar --null --ignore-failed-read -T - -cf - 2>/dev/null | tar -xf - -C "$work/src"
commit=$(git rev-parse --short=12 HEAD)
[ -z "$(git status --porcelain --untracked-files=no)" ] || commit="$commit+dirty"
DUALGUIDE_BUILD_COMMIT="$commit" "$venv/pip" wheel -q --no-deps "${offline[@]}" "$work/src" \
  -w "$work/dist" >"$work/build.log" 2>&1 || { cat "$work/build.log"; fail "pip wheel"; }
wheel=$(ls "$work"/dist/dualguide-*.whl)
step "built $(basename "$wheel") ($(du -k "$wheel" | cut -f1) KiB)"

step "installing it with its dependencies into a fresh virtual environment"
t_install=$SECONDS
"$venv/pip" install -q "${offline[@]}" "$wheel" >"$work/install.log" 2>&1 \
  || { cat "$work/install.log"; fail "pip install"; }
step "installed in $((SECONDS - t_install)) s"

# from here on: nothing of the checkout (not the folder, not its .venv, no DUALGUIDE_*)
cd "$work/run"
unset PYTHONPATH VIRTUAL_ENV
for name in $(env | sed -n 's/^\(DUALGUIDE_[A-Z0-9_]*\)=.*/\1/p'); do unset "$name"; done
export MUJOCO_GL="${MUJOCO_GL:-egl}" PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
export DUALGUIDE_CLIP_CACHE=0 DUALGUIDE_PREPARE_CLIPS=0 HOME="$work/home"
mkdir -p "$HOME"
dg="$venv/dualguide"

"$venv/python" - "$wheel" "$work/venv" "$repo" <<'EOF' || fail "the wheel's contents"
import sys, zipfile
wheel, venv, repo = sys.argv[1:]
names = set(zipfile.ZipFile(wheel).namelist())
needed = [
    "app/_build_info.py", "dualguide_data/alembic.ini", "dualguide_data/templates/base.html",
    "dualguide_data/templates/admin/login.html", "dualguide_data/static/participant.js",
    "dualguide_data/migrations/env.py", "dualguide_data/migrations/script.py.mako",
    "learners/evaluative/oracles/reaching-sim.zip", "learners/preference/pools/manifest.json",
    "sim/real/armsim-constraints.txt",
]
missing = [n for n in needed if n not in names]
assert not missing, f"not in the wheel: {missing}"
assert any(n.startswith("dualguide_data/migrations/versions/0001") for n in names)
import app, dualguide_data, learners, sim
for module in (app, dualguide_data, learners, sim):
    assert module.__file__.startswith(venv), f"{module.__name__} from {module.__file__}"
    assert not module.__file__.startswith(repo + "/"), module.__file__
print(f"  {len(names)} files; imports from {venv}")
EOF

step "dualguide --version"
version=$("$dg" --version)
echo "  $version"
[ "$version" = "dualguide $("$venv/python" -c 'from importlib.metadata import version; print(version("dualguide"))')+g$commit" ] \
  || fail "--version says '$version', the checkout is at $commit"

step "dualguide doctor"
"$dg" doctor --data-dir data | sed 's/^/  /' || fail "dualguide doctor"

step "dualguide serve --demo"
port=$("$venv/python" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
url="http://127.0.0.1:$port"
DUALGUIDE_DEMO_BUDGET=1 DUALGUIDE_DEMO_PARTICIPANTS=1 DUALGUIDE_EVAL_EPISODES=0 \
  setsid "$dg" serve --demo --port "$port" --data-dir data >serve.log 2>&1 &
server_pid=$!
"$venv/python" - "$url/admin/login" "$server_pid" <<'EOF' || { cat serve.log; fail "the login page"; }
import os, sys, time, urllib.request
url, pid = sys.argv[1], int(sys.argv[2])
deadline = time.monotonic() + 180
while True:
    try:
        with urllib.request.urlopen(url, timeout=5) as r:
            assert r.status == 200 and b"<form" in r.read(), "no login form"
            break
    except OSError:
        os.kill(pid, 0)  # raises once the server has exited
        assert time.monotonic() < deadline, f"{url} did not answer within 180 s"
        time.sleep(0.2)
print(f"  200 from {url}")
EOF
link=$(grep -o "$url/p/[A-Za-z0-9_-]*" serve.log | head -1)
[ -n "$link" ] || { cat serve.log; fail "no participant link printed"; }

step "dualguide bot (one participant, instructions to thanks)"
"$dg" bot --url "$url" --link "$link" --timeout 900 | tee bot.txt | sed 's/^/  /' \
  || { tail -40 serve.log; fail "dualguide bot"; }
answers=$(sed -n 's/^done .*: [0-9]* trials, \([0-9]*\) answers,.*/\1/p' bot.txt)

step "dualguide export"
for what in responses trials survey; do
  "$dg" export --data-dir data --what "$what" --out "$what.csv" | sed 's/^/  /' \
    || fail "dualguide export --what $what"
done
"$venv/python" - "$answers" "${version#dualguide }" <<'EOF' || fail "the exports"
import csv, sys
answers, code_version = int(sys.argv[1]), sys.argv[2]
responses = list(csv.DictReader(open("responses.csv")))
trials = list(csv.DictReader(open("trials.csv")))
survey = list(csv.DictReader(open("survey.csv")))
assert answers > 0 and len(responses) == answers, (len(responses), answers)
assert trials and {t["status"] for t in trials} == {"done"}, [t["status"] for t in trials]
assert survey, "no survey answers"
versions = {r["code_version"] for r in responses + trials}
assert versions == {code_version}, versions
print(f"  {len(responses)} answers, {len(trials)} trials done, code_version {code_version}")
EOF
stop_server

step "dualguide preference-pool (the shipped pool)"
"$dg" preference-pool --task reaching-sim 2>&1 | sed '/robosuite/d; s/^/  /' \
  || fail "dualguide preference-pool"

step "dualguide simulate (20 steps)"
"$dg" simulate --task reaching-sim --algo dref --seeds 1 --steps 20 --eval-episodes 1 \
  --out sim >simulate.log 2>&1 || { tail -40 simulate.log; fail "dualguide simulate"; }
[ -s sim/reaching-sim/summary.csv ] || { tail -40 simulate.log; fail "no summary.csv"; }
grep "dref_seed0" simulate.log | tail -1 | sed 's/.*reaching-sim dref_seed0/  dref_seed0/'

step "passed"
