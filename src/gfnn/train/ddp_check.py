"""Check data-parallel training end to end: ``torchrun ... -m gfnn.train.ddp_check``.

Trains a small MLP with dropout on a synthetic 2-D regression through
:func:`gfnn.train.train` (so the DDP path, sharding, logging and checkpointing are the
library's own), then all-gathers every parameter and checks that the replicas are
bit-identical. Rank 0 prints one JSON line::

    {"world_size": 2, "steps": 20, "agree": true, "max_abs_diff": 0.0, "first_losses": [...], ...,
     "gloo_threads_after_leave": 0}

``first_losses`` is every rank's data loss of step 1, on its own shard of the global batch:
with identical initial parameters the ranks' losses differ (each saw other rows) and their
mean is the single-process loss of step 1 (the whole global batch), which shows the batch was
sharded; replicas that then stay identical show that the gradients were all-reduced.
``gloo_threads_after_leave`` counts the gloo threads left once the process left the group
(:func:`gfnn.train.ddp.gloo_threads`; 0 when the group was freed, ``null`` off Linux).

Usage (CPU, gloo)::

    .venv/bin/torchrun --standalone --nproc_per_node=2 -m gfnn.train.ddp_check --steps 20 --out runs/ddp_check

Without torchrun it runs as a single process (world size 1), which gives the reference for
"a 2-process step equals a 1-process step on the same global batch" up to float rounding.
``--dump DIR`` writes each rank's parameters to ``DIR/rank<r>.safetensors``.
``--train-joins`` lets :func:`gfnn.train.train` join and leave the group itself (as the apps'
training does) and checks only that leaving freed it. Exit status 1 when the replicas
disagree or gloo threads outlived the group, on any rank.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gfnn.train.ddp_check", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dropout", type=float, default=0.2)
    ap.add_argument("--out", type=Path, default=None, help="out dir (checkpoints + CSV)")
    ap.add_argument("--dump", type=Path, default=None, help="write rank<r>.safetensors here")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--log-every", type=int, default=5)
    ap.add_argument("--val-every", type=int, default=10)
    ap.add_argument("--train-joins", action="store_true",
                    help="let gfnn.train.train join and leave the group itself (as the apps' training "
                         "does) and check only that leaving freed it: no parameter comparison")
    args = ap.parse_args(argv)

    import torch
    from safetensors.torch import save_file

    from gfnn.train import Callback, TrainConfig, ddp, train

    class FirstLoss(Callback):
        value = float("nan")

        def on_step(self, step: int, loss: float) -> None:
            if step == 1:
                self.value = loss

    torch.set_num_threads(1)
    owns = False if args.train_joins else ddp.init_distributed()
    try:
        torch.manual_seed(args.seed)  # rank 0's init wins anyway: DDP broadcasts it
        model = torch.nn.Sequential(
            torch.nn.Linear(2, 32), torch.nn.ReLU(), torch.nn.Dropout(args.dropout),
            torch.nn.Linear(32, 32), torch.nn.ReLU(), torch.nn.Linear(32, 1))
        g = torch.Generator().manual_seed(1234)
        x = torch.rand(1024, 2, generator=g) * 2 - 1
        y = torch.sin(3 * x[:, :1]) * torch.cos(2 * x[:, 1:])
        cfg = TrainConfig(steps=args.steps, batch_size=args.batch_size, seed=args.seed,
                          lr=1e-3, l2=0.1, progress=False, log_every=args.log_every,
                          val_every=args.val_every,
                          checkpoint_every=10)
        first = FirstLoss()
        res = train(model, {"x": x, "y": y}, cfg, val_data={"x": x[:256], "y": y[:256]},
                    out_dir=args.out, resume=args.resume, callbacks=[first])
        report = {"world_size": res.world_size, "steps": res.step, "start_step": res.start_step,
                  "loss": res.loss, "val_loss": res.val_loss, "optimizer": res.optimizer}
        agree = True
        if not args.train_joins:   # the group is still here: compare the replicas
            first_losses = [float(t) for t in ddp.all_gather_tensor(torch.tensor([first.value], dtype=torch.float64))]
            flat = torch.cat([p.detach().reshape(-1) for p in model.parameters()])
            gathered = ddp.all_gather_tensor(flat)
            diff = max(float((t - gathered[0]).abs().max()) for t in gathered)
            agree = all(torch.equal(t, gathered[0]) for t in gathered)
            report.update(agree=agree, max_abs_diff=diff, first_losses=first_losses)
        if args.dump is not None:
            args.dump.mkdir(parents=True, exist_ok=True)
            save_file({k: v.contiguous() for k, v in model.state_dict().items()},
                      str(args.dump / f"rank{ddp.rank()}.safetensors"))
        main_rank = ddp.is_main()
    finally:
        left = ddp.leave() if owns else ddp.gloo_threads()
    # after leaving the group: its gloo threads must be gone, or the process may abort at exit
    # (gfnn.train.ddp._import_world_default_users); every rank's exit status says so
    report["gloo_threads_after_leave"] = left
    if main_rank:
        print(json.dumps(report), flush=True)
    if left:
        print(f"rank {ddp.rank()}: {left} gloo threads outlived the process group", file=sys.stderr)
    return 0 if agree and not left else 1


if __name__ == "__main__":
    sys.exit(main())
