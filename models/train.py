"""Train the demo OSMI-3D model on synthetic data (issue 6), and its L1-only ablation (paper model (iv)).

Recipe (spec §12, issue 6): AdamW beta (0.9, 0.999), lr 5e-4 (linear warm-up over WARMUP steps, then cosine
decay to 10% of it), batch 32, dropout 0.1 (the transformer layers' own), L1 loss in normalised space with
the §12 vertex order for the first 88% of the steps, then PML (§11 Sinkhorn) for the rest. Every batch is
generated fresh from the train generator: sample j of step t is synth_data.generate_sample("train", seed,
t*32 + j, p_single(t)), so the data stream position is the step. Curriculum: p_single (the chance of a
1-object scene) is 1 for the first 12% of the steps, falls linearly to 0.1 at 40%, and stays there.

One run trains both models: L1 up to the switch step, snapshot of the full state (model, optimiser, lr
schedule, torch RNG; the data position is the step), PML to the end for the main model, then the snapshot
is restored and L1 continues to the end for the ablation. `--l1-only` runs the ablation alone and
reproduces it. Each model is the best-val-mIoU checkpoint over its own trajectory (the shared prefix
included). Validation: VAL_COUNT val-split samples (seed VAL_SEED), 2-3 objects.

Training PML: the §11 log-domain Sinkhorn, batched, unrolled for a fixed PML_TRAIN_ITERS = 100 iterations
with no early stop and autodiff through all of them (spec §9.1 used the same 100), in float64. Evaluation
PML (evaluate.py) uses the full §11 schedule.

At the end the two checkpoints are written as F16 safetensors with __metadata__ {"config", "text_encoder"},
and results.json holds evaluate.py's test metrics (TEST_COUNT samples of the test split, seed TEST_SEED)
for both models and the largest-object and mean-polygon baselines.

/usr/bin/python3 models/train.py --config models/configs/demo.json --steps N --seed S --out models/trained/
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import os
import sys
import time
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import evaluate  # noqa: E402
import synth_data  # noqa: E402
import text_embed  # noqa: E402
from config import load_config  # noqa: E402
from osmi3d import OSMI3D, load_checkpoint  # noqa: E402
from safetensors_io import save_file  # noqa: E402

BATCH = 32
LR = 5e-4
WARMUP = 100
PML_FRACTION = 0.12
PML_TRAIN_ITERS = 100
VAL_SEED, VAL_COUNT = 1, 256
TEST_SEED, TEST_COUNT = 1, 500


# Curriculum stages, as fractions of the steps: 1 object only, then mostly 2-object scenes (grounding among
# one distractor), then the test distribution's 2-3 objects with a few 1-object scenes kept.
STAGE_SINGLE_END, STAGE_TWO_END = 0.08, 0.35


def p_single(step: int, total: int) -> float:
    """Chance of a 1-object scene: 1 until 8%, falling to 0.25 at 25%, 0.25 to 35%, then 0.1 from 45% on."""
    f = step / total
    if f < STAGE_SINGLE_END:
        return 1.0
    if f < 0.25:
        return 1.0 - 0.75 * (f - STAGE_SINGLE_END) / (0.25 - STAGE_SINGLE_END)
    if f < STAGE_TWO_END:
        return 0.25
    if f < 0.45:
        return 0.25 - 0.15 * (f - STAGE_TWO_END) / (0.45 - STAGE_TWO_END)
    return 0.1


def max_objects(step: int, total: int) -> int:
    return 2 if step / total < STAGE_TWO_END else 3


# The lr stays at 5e-4 (after the warm-up) for the first half: session 2's run, cosine from the start, reached
# its floor while validation was still rising. Then cosine decay to 10% at the end.
CONSTANT_LR_END = 0.5


def lr_factor(step: int, total: int) -> float:
    if step < WARMUP:
        return (step + 1) / WARMUP
    start = max(WARMUP, int(CONSTANT_LR_END * total))
    if step < start:
        return 1.0
    t = (step - start) / max(1, total - start)
    return 0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * min(t, 1.0)))


def train_batch(seed: int, step: int, total: int, names: Sequence[str], rank: int = 0, world: int = 1):
    """This rank's share of global batch `step`: samples step*BATCH + rank*BATCH/world + j, so the data
    stream is the same for any number of processes."""
    per = BATCH // world
    samples = [synth_data.generate_sample("train", seed, step * BATCH + rank * per + j, p_single(step, total),
                                          max_objects(step, total))
               for j in range(per)]
    inputs = evaluate.batch_inputs(samples, names)
    gt = np.stack([s["gt_polygon"] for s in samples]) / np.array([synth_data.W, synth_data.H])
    return inputs, torch.from_numpy(gt.astype(np.float32))


def l1_loss(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    return (pred - gt).abs().mean()


def pml_batch(pred: torch.Tensor, gt: torch.Tensor, reg: float, iters: int = PML_TRAIN_ITERS) -> torch.Tensor:
    """Mean over the batch of the §11 <C, P~>, log-domain Sinkhorn, all samples at once, float64."""
    p, y = pred.to(torch.float64), gt.to(torch.float64)
    diff = p[:, :, None, :] - y[:, None, :, :]
    cost = torch.sqrt((diff * diff).sum(-1) + 1e-12)          # [B, n', n]
    n_a, n_b = cost.shape[1], cost.shape[2]
    log_a, log_b = -math.log(n_a), -math.log(n_b)
    m = -cost / reg
    f = torch.zeros(cost.shape[0], n_a, dtype=torch.float64)
    g = torch.zeros(cost.shape[0], n_b, dtype=torch.float64)
    for _ in range(iters):
        g = log_b - torch.logsumexp(m + f[:, :, None], dim=1)
        f = log_a - torch.logsumexp(m + g[:, None, :], dim=2)
    plan = torch.exp(m + f[:, :, None] + g[:, None, :])
    return (cost * plan).sum((1, 2)).mean()


def checkpoint_metadata(cfg) -> Dict[str, str]:
    return {"config": cfg.to_json(), "text_encoder": text_embed.NAME}


def save_checkpoint(cfg, state: Dict[str, torch.Tensor], path: str, dtype: str = "F16") -> None:
    dtypes = {n: dtype for n, t in state.items() if t.is_floating_point()}
    save_file({n: t.detach().cpu().contiguous() for n, t in state.items()}, path, checkpoint_metadata(cfg),
              dtypes)


class Logger:
    def __init__(self, out_dir: str, tag: str):
        self.curve_path = os.path.join(out_dir, f"curve{tag}.json")
        self.curve: Dict[str, List[dict]] = {"train": [], "val": []}
        self.t0 = time.time()

    def wall(self) -> float:
        return time.time() - self.t0

    def train(self, **row):
        row["wall_s"] = round(self.wall(), 1)
        self.curve["train"].append(row)
        print(f"step {row['step']:5d}  {row['branch']:<6} {row['phase']:<3}  loss {row['loss']:.5f}  "
              f"lr {row['lr']:.2e}  p_single {row['p_single']:.2f}  max_obj {row['max_objects']}  "
              f"{row['step_s']:.3f} s/step  "
              f"wall {row['wall_s']:.0f} s", flush=True)

    def val(self, **row):
        row["wall_s"] = round(self.wall(), 1)
        self.curve["val"].append(row)
        print(f"eval step {row['step']:5d}  {row['branch']:<6}  val mIoU {row['miou']:.2f}  P@0.5 {row['p50']:.2f}  "
              f"P@0.7 {row['p70']:.2f}{'  (best)' if row['best'] else ''}", flush=True)
        self.flush()

    def flush(self):
        with open(self.curve_path, "w") as f:
            json.dump(self.curve, f, indent=0)


class Trainer:
    """One process of the run. With world > 1 the model is wrapped in DistributedDataParallel (gloo, CPU):
    each rank computes BATCH/world samples of the global batch and the gradients are averaged, so AdamW sees
    the mean loss over all BATCH samples. BatchNorm statistics are per rank (BATCH/world samples each);
    DDP broadcasts rank 0's running statistics at every forward."""

    def __init__(self, cfg, seed: int, steps: int, log: Optional[Logger], eval_every: int, log_every: int, val,
                 rank: int = 0, world: int = 1):
        self.cfg, self.seed, self.steps, self.log = cfg, seed, steps, log
        self.eval_every, self.log_every, self.val = eval_every, log_every, val
        self.rank, self.world = rank, world
        torch.manual_seed(seed)  # identical initial weights on every rank
        self.core = OSMI3D(cfg).train()
        if world > 1:
            from torch.nn.parallel import DistributedDataParallel
            self.model = DistributedDataParallel(self.core)
        else:
            self.model = self.core
        torch.manual_seed(seed + 1000003 * rank)  # each rank its own dropout stream
        self.opt = torch.optim.AdamW(self.core.parameters(), lr=LR, betas=(0.9, 0.999))
        self.sched = torch.optim.lr_scheduler.LambdaLR(self.opt, lambda s: lr_factor(s, steps))
        self.step = 0
        self.best = (-1.0, -1, None)   # (val mIoU, step, state_dict)
        self.best_paths: List[str] = []  # where the current branch's best checkpoint is written (rank 0)

    def snapshot(self) -> dict:
        return copy.deepcopy({"model": self.core.state_dict(), "opt": self.opt.state_dict(),
                              "sched": self.sched.state_dict(), "rng": torch.get_rng_state(),
                              "step": self.step, "best": self.best})

    def restore(self, snap: dict) -> None:
        snap = copy.deepcopy(snap)
        self.core.load_state_dict(snap["model"])
        self.opt.load_state_dict(snap["opt"])
        self.sched.load_state_dict(snap["sched"])
        torch.set_rng_state(snap["rng"])
        self.step, self.best = snap["step"], snap["best"]

    def _gather(self, values: list) -> list:
        if self.world == 1:
            return values
        import torch.distributed as dist
        parts = [None] * self.world
        dist.all_gather_object(parts, values)
        return [v for part in parts for v in part]

    def evaluate_val(self, branch: str) -> None:
        # every rank scores its slice of the validation set (rank::world); the gathered IoUs are in rank
        # order, not sample order, which the means and precisions do not depend on
        res = evaluate.evaluate(self.core, self.val[self.rank::self.world], with_pml=False)
        self.core.train()
        ious = self._gather(res["ious"])
        miou = 100.0 * evaluate.miou(ious)
        is_best = miou > self.best[0]
        if is_best:
            self.best = (miou, self.step, copy.deepcopy(self.core.state_dict()) if self.rank == 0 else None)
            if self.rank == 0:
                for path in self.best_paths:  # on disk at once, so an interrupted run still leaves its best models
                    save_checkpoint(self.cfg, self.best[2], path)
        if self.log is not None:
            self.log.val(step=self.step, branch=branch, miou=miou, p50=100.0 * evaluate.precision_at(ious, 0.5),
                         p70=100.0 * evaluate.precision_at(ious, 0.7), best=is_best)

    def _mean_over_ranks(self, value: float) -> float:
        if self.world == 1:
            return value
        import torch.distributed as dist
        t = torch.tensor([value], dtype=torch.float64)
        dist.all_reduce(t)
        return float(t[0]) / self.world

    def run(self, until: int, phase: str, branch: str) -> None:
        names = self.core.input_names()
        acc, n_acc, t_last = 0.0, 0, time.time()
        while self.step < until:
            inputs, gt = train_batch(self.seed, self.step, self.steps, names, self.rank, self.world)
            pred = self.model(**inputs)
            loss = l1_loss(pred, gt) if phase == "l1" else pml_batch(pred, gt, self.cfg.pml_reg)
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
            self.sched.step()
            self.step += 1
            acc, n_acc = acc + float(loss), n_acc + 1
            if self.step % self.log_every == 0 or self.step == until:
                now = time.time()
                mean_loss = self._mean_over_ranks(acc / n_acc)
                if self.log is not None:
                    self.log.train(step=self.step, branch=branch, phase=phase, loss=mean_loss,
                                   lr=self.sched.get_last_lr()[0], p_single=p_single(self.step - 1, self.steps),
                                   max_objects=max_objects(self.step - 1, self.steps),
                                   step_s=(now - t_last) / n_acc)
                acc, n_acc, t_last = 0.0, 0, now
            if self.step % self.eval_every == 0 or self.step == self.steps:
                self.evaluate_val(branch)


def test_results(cfg, out_dir: str, files: Dict[str, str]) -> Dict:
    test = [synth_data.generate_sample("test", TEST_SEED, i) for i in range(TEST_COUNT)]
    rows = {}
    for name, path in files.items():
        _, model = load_checkpoint(path)
        rows[name] = evaluate.evaluate(model, test)
    for kind in ("largest", "mean"):
        pred = evaluate.baseline_predictions(kind, test, cfg.W, cfg.H)
        rows[f"baseline_{kind}"] = evaluate.score(pred, test, cfg.W, cfg.H, cfg.pml_reg)
    subsets = {"2_objects": [s["num_objects"] == 2 for s in test], "3_objects": [s["num_objects"] == 3 for s in test],
               "reference_out_of_frame": [not s["reference_in_frame"] for s in test],
               "needs_relation": [s["expression"].get("relation") is not None and
                                  sum(o["category"] == s["objects"][s["target_index"]]["category"]
                                      for o in s["objects"]) > 1 for s in test]}
    for r in rows.values():
        ious = np.asarray(r.pop("ious"))
        r["subsets"] = {name: {"n": int(np.sum(sel)), "miou": 100.0 * float(ious[np.asarray(sel)].mean()),
                               "p50": 100.0 * float(np.mean(ious[np.asarray(sel)] > 0.5))}
                        for name, sel in subsets.items() if any(sel)}
    return {"split": "test", "seed": TEST_SEED, "count": TEST_COUNT, "rows": rows}


def run_training(rank: int, world: int, args, init_file: str) -> None:
    """One process: rank 0 logs, validates (its share), saves the checkpoints and writes the results."""
    torch.set_num_threads(1)
    if world > 1:
        import torch.distributed as dist
        dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world)
    cfg = load_config(args.config)
    tag = "_l1only" if args.l1_only else ""
    log = Logger(args.out, tag) if rank == 0 else None
    val = [synth_data.generate_sample("val", VAL_SEED, i) for i in range(args.val_count)]
    tr = Trainer(cfg, args.seed, args.steps, log, args.eval_every, args.log_every, val, rank, world)
    switch = args.steps if args.l1_only else int(round((1.0 - PML_FRACTION) * args.steps))
    if log is not None:
        print(f"train: {args.steps} steps, seed {args.seed}, {world} process(es) x {BATCH // world} samples, "
              f"switch to PML at {switch}, {'L1-only' if args.l1_only else 'main + L1-only ablation'}", flush=True)
    files = {"l1only": os.path.join(args.out, "demo_l1only.safetensors")}
    if args.l1_only:
        tr.best_paths = [files["l1only"]]
        tr.run(args.steps, "l1", "l1only")
        summary = {"l1only": {"best_val_miou": tr.best[0], "best_step": tr.best[1]}}
    else:
        files["main"] = os.path.join(args.out, "demo.safetensors")
        tr.best_paths = [files["main"], files["l1only"]]
        tr.run(switch, "l1", "shared")
        snap = tr.snapshot()
        tr.best_paths = [files["main"]]
        tr.run(args.steps, "pml", "main")
        summary = {"main": {"best_val_miou": tr.best[0], "best_step": tr.best[1]}}
        tr.restore(snap)
        tr.best_paths = [files["l1only"]]
        tr.run(args.steps, "l1", "l1only")
        summary["l1only"] = {"best_val_miou": tr.best[0], "best_step": tr.best[1]}
    if world > 1:
        import torch.distributed as dist
        dist.barrier()
        dist.destroy_process_group()
    if log is None:
        return
    log.curve["summary"] = dict(summary, steps=args.steps, seed=args.seed, switch=switch, processes=world,
                                wall_s=round(log.wall(), 1))
    log.flush()
    print(f"train: done in {log.wall():.0f} s: {json.dumps(summary)}", flush=True)
    if not args.no_test:
        torch.set_num_threads(max(1, world))
        res = test_results(cfg, args.out, files)
        res["training"] = log.curve["summary"]
        with open(os.path.join(args.out, f"results{tag}.json"), "w") as f:
            json.dump(res, f, indent=1)
        for name, r in res["rows"].items():
            print(f"test {name:<18} mIoU {r['miou']:.2f}  P@0.5 {r['p50']:.2f}  P@0.7 {r['p70']:.2f}  "
                  f"PML {r['pml']:.5f}  n {r['n']}", flush=True)


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description="Train the demo OSMI-3D model (and its L1-only ablation).")
    ap.add_argument("--config", required=True)
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--l1-only", action="store_true", help="train only the L1-only ablation")
    ap.add_argument("--procs", type=int, default=2,
                    help="data-parallel processes, 1 thread each (default 2: the small convs of the demo "
                         "config do not speed up with 2 intra-op threads, two processes do)")
    ap.add_argument("--eval-every", type=int, default=250)
    ap.add_argument("--log-every", type=int, default=50)
    ap.add_argument("--val-count", type=int, default=VAL_COUNT)
    ap.add_argument("--no-test", action="store_true", help="skip the test-split results.json")
    args = ap.parse_args(argv)
    if args.steps < 1:
        print(f"train: --steps must be >= 1, got {args.steps}", file=sys.stderr)
        return 2
    if args.procs < 1 or BATCH % args.procs:
        print(f"train: --procs must divide the batch size {BATCH}, got {args.procs}", file=sys.stderr)
        return 2
    try:
        load_config(args.config)
        os.makedirs(args.out, exist_ok=True)
    except (OSError, ValueError) as exc:
        print(f"train: {exc}", file=sys.stderr)
        return 1
    if args.procs == 1:
        run_training(0, 1, args, "")
        return 0
    import tempfile
    import torch.multiprocessing as mp
    with tempfile.TemporaryDirectory() as tmp:
        mp.spawn(run_training, args=(args.procs, args, os.path.join(tmp, "rendezvous")), nprocs=args.procs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
