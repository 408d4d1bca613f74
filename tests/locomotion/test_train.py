"""LocomotionTrainConfig -> the core TrainConfig."""


def test_train_config_passes_every_shared_field_to_the_core_trainer():
    from dataclasses import fields

    from gfnn.locomotion.train import LocomotionTrainConfig
    from gfnn.train import TrainConfig

    shared = {f.name for f in fields(TrainConfig)} & {f.name for f in fields(LocomotionTrainConfig)}
    assert {"steps", "batch_size", "lr", "l2", "l2_reading", "loss", "seed", "num_threads"} <= shared
    # every shared field set away from its default (and from the core trainer's), so a field
    # that is not passed on shows as the default arriving
    other = dict(steps=123, batch_size=8, lr=0.5, l2=0.25, l2_reading="sum", grid_smoothness=3.0, loss="mse",
                 seed=7, log_every=3, val_every=11, checkpoint_every=13, progress=False, num_threads=2)
    assert set(other) == shared, "a new shared field: give it a non-default value here"
    d_loc, d_core = LocomotionTrainConfig(), TrainConfig()
    # each field differs from the core's default in at least one of the two configs below
    assert all(v != getattr(d_loc, n) for n, v in other.items())
    assert all(v != getattr(d_core, n) or getattr(d_loc, n) != getattr(d_core, n) for n, v in other.items())
    t = LocomotionTrainConfig(**other).train_config()
    assert {n: getattr(t, n) for n in shared} == other
    t0 = d_loc.train_config()
    assert {n: getattr(t0, n) for n in shared} == {n: getattr(d_loc, n) for n in shared}


def test_rolling_start_is_the_example_closest_to_straight_motion_at_the_speed(small_data):
    import numpy as np

    from gfnn.locomotion.features import pack_input, unpack_input
    from gfnn.locomotion.train import rolling_start_example

    d = small_data
    s = d.spec
    x = d.x_train[:50].copy()
    n = s.past + s.future
    i = np.arange(-s.past, s.future)
    # plant an exactly straight 60 cm/s row and a straight 100 cm/s row among real examples
    for j, v in ((17, 60.0), (31, 100.0)):
        p = unpack_input(x[j], s)
        tp = np.stack([v * i * s.step / s.fps, np.zeros(n)], -1)
        td = np.tile([1.0, 0.0], (n, 1))
        x[j] = pack_input(tp, td, p["joint_pos"], p["joint_vel"])
    assert np.array_equal(rolling_start_example(x, s, 60.0), x[17])
    assert np.array_equal(rolling_start_example(x, s, 100.0), x[31])
