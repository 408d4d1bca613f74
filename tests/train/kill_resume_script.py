"""Subprocess body for test_train_kill.py: train TinyNet, optionally slowly, optionally resumed.

usage: python kill_resume_script.py OUT_DIR STEPS SLEEP_S RESUME(0/1) PARAMS_OUT
Appends each finished step to OUT_DIR/steps.txt so the test knows where the kill landed.
"""

import sys
import time
from pathlib import Path

import torch
from safetensors.torch import save_file

sys.path.insert(0, str(Path(__file__).parent))
from train_helpers import make_data, make_model  # noqa: E402

from gfnn.train import Callback, TrainConfig, train  # noqa: E402


class Slow(Callback):
    def __init__(self, path: Path, sleep: float):
        self.fh = open(path, "a")
        self.sleep = sleep

    def on_step(self, step, loss):
        self.fh.write(f"{step}\n")
        self.fh.flush()
        if self.sleep:
            time.sleep(self.sleep)


def run(out, steps, sleep, resume, params_out) -> str:
    """Train (also called in-process by the test for the uninterrupted reference)."""
    torch.set_num_threads(1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = TrainConfig(steps=int(steps), batch_size=32, l2=0.5, checkpoint_every=40,
                      log_every=20, val_every=40, progress=False)
    model = make_model(4, dropout=0.2)
    res = train(model, make_data(300), cfg, val_data=make_data(64, 1), out_dir=out,
                resume=resume == "1", callbacks=[Slow(out / "steps.txt", float(sleep))])
    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(params_out))
    return f"done start={res.start_step} step={res.step}"


def main() -> None:
    print(run(*sys.argv[1:6]), flush=True)


if __name__ == "__main__":
    main()
