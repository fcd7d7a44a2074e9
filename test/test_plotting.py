"""PathPlotter: the replay's figure drawn in a child process."""
import numpy as np

from diffbot.plotting import PathPlotter


def test_the_figure_is_written_by_the_child(tmp_path):
    path = tmp_path / 'paths.png'
    with PathPlotter() as plotter:
        plotter.plot_paths(path, {'ekf': np.c_[np.linspace(0, 1, 50), np.zeros(50)]}, title='t')
        assert plotter.wait() is None
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_a_figure_that_cannot_be_written_is_one_line(tmp_path):
    with PathPlotter() as plotter:
        plotter.plot_paths(tmp_path / 'missing' / 'paths.png', {'ekf': np.zeros((2, 2))})
        error = plotter.wait()
    assert error.startswith('trajectory plot not written:') and '\n' not in error


def test_a_plotter_left_unasked_ends_its_child():
    plotter = PathPlotter()
    plotter.close()
    assert plotter._process.exitcode == 0
