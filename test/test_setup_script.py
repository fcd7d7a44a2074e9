"""``source scripts/setup.sh``, the interactive environment, leaves the caller's shell as it was
(issue 24): its options (set -o, shopt, $-) unchanged, a failing command afterwards does not end
the shell, and the environment (ROS, the workspace, the venv's python) is set; a set-up that
fails returns 1 and sets nothing. Each case runs an interactive bash (``bash -i``, no rc files)."""
import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: Prints the shell's options, sources the set-up, prints them again, then fails a command.
SCRIPT = '''
{before}
options() {{ set +o; shopt -p; echo "flags $-"; }}
options > "$OUT/before"
source scripts/setup.sh
echo "rc=$?"
options > "$OUT/after"
false
echo "still here"
command -v roslaunch || echo "no roslaunch"
python -c 'import sys; print("python", sys.prefix)'
'''


def interactive(tmp_path, before='', env=None):
    """Run SCRIPT in ``bash -i`` from the repository; (stdout, options before, options after)."""
    proc = subprocess.run(['bash', '--norc', '--noprofile', '-i', '-c', SCRIPT.format(before=before)],
                          cwd=REPO, capture_output=True, text=True, timeout=900, stdin=subprocess.DEVNULL,
                          env={**(env or _clean_env()), 'OUT': str(tmp_path)})
    return proc.stdout, (tmp_path / 'before').read_text(), (tmp_path / 'after').read_text()


def _clean_env():
    return {k: v for k, v in os.environ.items() if k not in ('DIFFBOT_WS',)}


def test_sourcing_sets_the_environment_and_leaves_the_shells_options_as_they_were(tmp_path):
    out, before, after = interactive(tmp_path)
    assert 'rc=0' in out
    assert after == before
    assert 'set +o errexit' in after and 'set +o nounset' in after and 'set +o pipefail' in after
    assert 'still here' in out                              # `false` did not end the shell
    assert '/roslaunch' in out
    assert f'python {REPO / ".venv"}' in out


def test_a_caller_with_nounset_keeps_it_and_gets_the_environment(tmp_path):
    out, before, after = interactive(tmp_path, before='set -u')
    assert 'rc=0' in out and after == before and 'set -o nounset' in after
    assert '/roslaunch' in out


def test_a_failing_set_up_returns_1_sets_nothing_and_leaves_the_shell_alive(tmp_path):
    env = {**_clean_env(), 'DIFFBOT_WS': '/proc/diffbot-no-workspace-here'}     # cannot be made
    env['PATH'] = ':'.join(p for p in env['PATH'].split(':') if '.venv' not in p)
    out, before, after = interactive(tmp_path, env=env)
    assert 'rc=1' in out and after == before
    assert 'still here' in out
    assert f'python {REPO / ".venv"}' not in out            # the venv's python not put first
