"""LocomotionTrainConfig -> the core TrainConfig."""


def test_train_config_passes_every_shared_field_to_the_core_trainer():
    from dataclasses import fields

    from gfnn.locomotion.train import LocomotionTrainConfig
    from gfnn.train import TrainConfig

    c = LocomotionTrainConfig(steps=123, lr=0.5, l2=0.25, seed=7, val_every=11, checkpoint_every=13, log_every=3)
    t = c.train_config()
    shared = {f.name for f in fields(TrainConfig)} & {f.name for f in fields(LocomotionTrainConfig)}
    assert {"steps", "batch_size", "lr", "l2", "l2_reading", "loss", "seed", "num_threads"} <= shared
    assert all(getattr(t, n) == getattr(c, n) for n in shared)
    assert (t.steps, t.lr, t.l2, t.seed, t.val_every) == (123, 0.5, 0.25, 7, 11)
