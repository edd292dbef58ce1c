"""The training machinery's parts, each against the way it was computed before (same process).

    .venv/bin/python bench/bench_training.py [--repeats N]

Prints, each as milliseconds and a ratio to its baseline measured here and now:

- the defence rollouts' batched forward (96 windows, numpy) with numpy's BLAS on its default
  threads vs on one (``trainers/threads.py``);
- the defence penalties, autograd vs the gradient written out (``_Penalty``), value and grad;
- Adam over the defence model's ~1M weights: the single-tensor loop vs the fused kernel;
- the recogniser's dropout (16 × 256 × 100): ``torch.dropout`` vs the ``torch.rand`` mask;
- a recogniser layer as torch's dilated ``Conv1d`` vs the same conv undilated over the input
  reshaped by the dilation (the form a dilated conv can take when torch's is slow);
- one training step of each model at the quick and paper presets, torch on one thread, and
  what that makes the paper preset's steps on this CPU.

The machine is shared: each figure is the best of ``--repeats`` runs; read ratios, not times.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from threadpoolctl import threadpool_limits

from touche.skeleton import default_skeleton
from trainers.defence.config import preset_config as defence_preset
from trainers.defence.model import build_model
from trainers.gesture.config import preset_config as gesture_preset
from trainers.gesture.model import Dropout, GestureNet


def best_ms(fn, repeats: int, inner: int = 5) -> float:
    fn()
    out = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        out = min(out, (time.perf_counter() - t) / inner * 1e3)
    return out


def row(name: str, base: float, new: float, labels=("before", "now")) -> None:
    print(f"{name:<44} {labels[0]} {base:8.2f} ms   {labels[1]} {new:8.2f} ms   x{base / new:5.1f}")


def defence_model():
    cfg = defence_preset("quick")
    m = build_model(cfg, 24, np.zeros(3))
    for W, _ in m.weights():
        W.data += torch.randn_like(W) * 0.05
    return cfg, m


def bench_rollout_forward(repeats: int) -> None:
    _cfg, m = defence_model()
    net = m.to_numpy(default_skeleton())
    z = np.random.default_rng(0).standard_normal((96, m.dims[0])).astype(np.float32)
    w = np.random.default_rng(1).random((96, net.n_grid)).astype(np.float32)
    base = best_ms(lambda: net.forward_normalised(z, w), repeats)
    with threadpool_limits(1, user_api="blas"):
        new = best_ms(lambda: net.forward_normalised(z, w), repeats)
    row(f"rollout forward, BLAS {os.cpu_count()} threads -> 1", base, new)


def bench_penalty(repeats: int) -> None:
    _cfg, m = defence_model()

    def autograd():
        m.zero_grad()
        total = torch.zeros(())
        for W, _ in m.weights():
            total = total + 10.0 * W.pow(2).mean() + 1.0 * (W - W.mean(0, keepdim=True)).pow(2).mean() * W.shape[1]
        total.backward()

    def written():
        m.zero_grad()
        m.penalties(10.0, 1.0).backward()

    row("defence penalties + gradient", best_ms(autograd, repeats), best_ms(written, repeats))


def bench_adam(repeats: int) -> None:
    _cfg, m = defence_model()
    for p in m.parameters():
        p.grad = torch.randn_like(p) * 1e-3
    single = torch.optim.Adam(m.parameters(), lr=1e-4, foreach=False)
    fused = torch.optim.Adam(m.parameters(), lr=1e-4, fused=True)
    row("Adam step, 1M weights: single -> fused", best_ms(single.step, repeats), best_ms(fused.step, repeats))


def bench_dropout(repeats: int) -> None:
    h = torch.randn(16, 100, 259)
    ours = Dropout(0.5).train()
    row("dropout p=0.5: torch.dropout -> rand mask", best_ms(lambda: F.dropout(h, 0.5, True), repeats),
        best_ms(lambda: ours(h), repeats))


def bench_dilated_conv(repeats: int) -> None:
    for c_in, d in ((14, 4), (100, 4)):
        _conv_case(c_in, d, repeats)


def _conv_case(c_in: int, d: int, repeats: int) -> None:
    conv = torch.nn.Conv1d(c_in, 100, 4, dilation=d)
    x = torch.randn(16, c_in, 256 + 3 * d, requires_grad=True)

    def dilated():
        conv(x).sum().backward()

    def reshaped():  # (B, C, T) -> (B·d, C, T/d): each phase of the dilation is an undilated conv
        b, c, t = x.shape
        xs = x.reshape(b, c, t // d, d).permute(0, 3, 1, 2).reshape(b * d, c, t // d)
        F.conv1d(xs, conv.weight, conv.bias).sum().backward()

    row(f"conv {c_in}->100 k4 d{d} fwd+bwd: dilated vs reshaped", best_ms(dilated, repeats), best_ms(reshaped, repeats),
        ("dilated", "reshaped"))


def bench_steps(repeats: int) -> None:
    for preset in ("quick", "paper"):
        _gesture_step(preset, repeats)
        _defence_step(preset, repeats)


def _gesture_step(preset: str, repeats: int) -> None:
    from trainers.loop import adam

    cfg = gesture_preset(preset)
    model = GestureNet(cfg).train()
    opt = adam(model.parameters(), cfg.lr)
    x = torch.randn(cfg.batch_size, cfg.window, 14)

    def step():
        logits, prog = model(x)
        (logits.float().pow(2).mean() + prog.mean()).backward()
        opt.step()
        opt.zero_grad()

    paper = preset == "paper"
    ms = best_ms(step, max(1, repeats // 4) if paper else repeats, inner=1 if paper else 5)
    print(f"recogniser step, {preset:<6} (B {cfg.batch_size}, T {cfg.window}): {ms:9.1f} ms"
          f"  -> {cfg.steps} steps {cfg.steps * ms / 3.6e6:6.2f} h")


def _defence_step(preset: str, repeats: int) -> None:
    from trainers.defence.train import TrainForward
    from trainers.loop import adam

    cfg = defence_preset(preset)
    model = build_model(cfg, 24, np.zeros(3)).train()
    net, opt = TrainForward(model, cfg), adam(model.parameters(), cfg.lr)
    z, tips = torch.randn(cfg.batch, model.dims[0]), torch.rand(cfg.batch, 3)

    def step():
        pred, pen = net(z, tips)
        (pred.pow(2).sum(1).mean() + pen).backward()
        opt.step()
        opt.zero_grad()

    ms = best_ms(step, repeats)
    print(f"defence step,    {preset:<6} (B {cfg.batch}):          {ms:9.1f} ms"
          f"  -> {cfg.steps} steps {cfg.steps * ms / 3.6e6:6.2f} h (rollouts and validation not counted)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    torch.set_num_threads(1)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; torch {torch.__version__}, 1 thread")
    for bench in (bench_rollout_forward, bench_penalty, bench_adam, bench_dropout, bench_dilated_conv, bench_steps):
        bench(args.repeats)


if __name__ == "__main__":
    main()
