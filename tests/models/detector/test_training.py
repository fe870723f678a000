import numpy as np

from models.detector.data import make_frames
from models.detector.train import TrainConfig, train


def test_a_short_training_run_on_a_handful_of_frames_lowers_the_loss() -> None:
    frames = make_frames("ci", seed=3, n_phantoms=2, frames_per_phantom=12)
    assert frames.images.shape == (24, 120, 160) and frames.visible.any() and not frames.visible.all()
    result = train(TrainConfig(seed=0, epochs=6, batch_size=8, lr=3e-3, threads=1), frames)
    assert np.isfinite(result.epoch_losses).all()
    assert result.epoch_losses[-1] < 0.5 * result.epoch_losses[0]


def test_frame_generation_is_seeded() -> None:
    a = make_frames("ci", seed=5, n_phantoms=1, frames_per_phantom=4)
    b = make_frames("ci", seed=5, n_phantoms=1, frames_per_phantom=4)
    np.testing.assert_array_equal(a.images, b.images)
    np.testing.assert_array_equal(a.col_px, b.col_px)
    c = make_frames("eval", seed=5, n_phantoms=1, frames_per_phantom=4)
    assert not np.array_equal(a.images, c.images)
