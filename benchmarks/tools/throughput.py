"""Frames/s of our training loop at the paper's settings, beside a plain-PyTorch loop and SB3.

Every measurement runs in a fresh subprocess with the given torch thread count,
for ``--frames`` env frames (the first 256 fill the buffer, then one detector
step and one Q step per frame at batch 256), and the three implementations are
interleaved repeat by repeat so machine noise hits them alike. Reported: the
median over ``--repeats``, the ratios, the FLOPs of one frame's updates, the
achieved GFLOP/s against a 256x512x256 matmul measured in the same run, and each
run's peak RSS (buffer capacity 1e6). Results go to ``benchmarks/results/throughput.md``.

Examples (from the repo root):
    python -m benchmarks.tools.throughput --frames 1280 --repeats 3 --threads 1
    git worktree add ../before HEAD~3 && python -m benchmarks.tools.throughput --baseline ../before --no-sb3
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.common import ENVS, RESULTS, ROOT, git_commit
from torchrl_novelty.app.metrics import cpu_model

OUT = RESULTS / "throughput.md"
SIZES = {"CartPole-v1": (4, 2), "Acrobot-v1": (6, 3), "MountainCar-v0": (2, 3), "LunarLander-v3": (8, 4)}

CHILD = r"""
import json, resource, sys, tempfile, torch
torch.set_num_threads({threads})
impl, env_id, env_name, frames, intrinsic, knobs = {args!r}
if impl in ("ours", "baseline"):
    from hydra import compose, initialize_config_dir
    from torchrl_novelty.app.train import train
    overrides = [f"env={{env_name}}", "reward=" + ("intrinsic" if intrinsic else "extrinsic"),
                 f"budget.max_frames={{frames}}", "logger.progress=false", "logger.backend=none",
                 "logger.checkpoint_every=0", "threads={threads}", *knobs]
    with initialize_config_dir(config_dir={conf!r}, version_base=None):
        cfg = compose(config_name="config", overrides=overrides)
    summary = train(cfg, tempfile.mkdtemp())
    fps = summary["frames"] / summary["wall_time"]
elif impl == "plain":
    from benchmarks.tools.plain_dqn import run
    fps = run(env_id, frames, intrinsic=intrinsic)["fps"]
else:
    import time, gymnasium as gym
    from stable_baselines3 import DQN
    model = DQN("MlpPolicy", gym.make(env_id), learning_rate=3e-4, buffer_size=1_000_000, learning_starts=256,
                batch_size=256, tau=0.01, gamma=0.99, train_freq=1, gradient_steps=1, target_update_interval=1,
                max_grad_norm=1.0, policy_kwargs=dict(net_arch=[512, 256]), seed=0, device="cpu")
    start = time.perf_counter()
    model.learn(total_timesteps=frames)
    fps = frames / (time.perf_counter() - start)
print(json.dumps({{"fps": fps, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""


def measure(impl: str, env_id: str, frames: int, intrinsic: bool, threads: int, knobs: tuple = (),
            baseline: Path | None = None) -> dict:
    """One fresh-process run of ``impl``; ``baseline`` is the checkout whose package ``impl="baseline"`` runs."""
    tree = baseline if impl == "baseline" else ROOT
    code = CHILD.format(threads=threads, args=(impl, env_id, ENVS[env_id], frames, intrinsic, list(knobs)),
                        conf=str(tree / "conf"))
    environment = {**os.environ, "OMP_NUM_THREADS": str(threads), "PYTHONWARNINGS": "ignore"}
    if impl == "baseline":
        environment["PYTHONPATH"] = str(tree)
    # ``python -c`` puts its cwd first on sys.path: the repo root's ``benchmarks`` and ``torchrl_novelty``, or
    # the baseline checkout's ``torchrl_novelty``
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=environment, cwd=tree)
    if result.returncode != 0:
        raise RuntimeError(f"{impl} {env_id} failed:\n{result.stderr[-2000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def update_flops(n_obs: int, n_actions: int, intrinsic: bool, batch: int = 256) -> float:
    """FLOPs of one frame at the paper's settings (linear layers only: 2 FLOPs per MAC)."""
    def macs(sizes):
        return sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))
    q = macs((n_obs, 512, 256)) + 256 * (n_actions + 1)
    ls = max(1, n_obs // 2)
    ae = macs((n_obs, 128, 64, 32, 16, ls, 16, 32, 64, 128, n_obs))
    flops = 2 * batch * q * (1 + 1 + 2)  # target forward on s', online forward on s, backward (2x forward)
    flops += 2 * q  # the acting forward pass, one observation
    if intrinsic:
        flops += 2 * batch * ae * (1 + 1 + 2)  # reward on s', forward on s, backward
        flops += 2 * ae  # the env's measuring copy, one observation
    return flops


def matmul_gflops(threads: int, dtype: str = "float32") -> float:
    """GFLOP/s of a 256x512x256 matmul (``F.linear``) in ``dtype``."""
    import torch

    torch.set_num_threads(threads)
    a, w = torch.randn(256, 512, dtype=getattr(torch, dtype)), torch.randn(256, 512, dtype=getattr(torch, dtype))
    for _ in range(50):
        torch.nn.functional.linear(a, w)
    start, n = time.perf_counter(), 500
    for _ in range(n):
        torch.nn.functional.linear(a, w)
    return 2 * 256 * 512 * 256 * n / (time.perf_counter() - start) / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1280)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, nargs="+", default=[1])
    parser.add_argument("--envs", nargs="+", default=list(ENVS))
    parser.add_argument("--no-sb3", action="store_true")
    parser.add_argument("--baseline", type=Path, default=None,
                        help="a checkout of another commit (git worktree add DIR COMMIT): its loop runs interleaved too")
    parser.add_argument("--out", type=Path, default=OUT, help="the results file")
    parser.add_argument("--knobs", action="store_true",
                        help="instead: the effect of each speed knob of our loop, as a ratio to its defaults")
    args = parser.parse_args()
    if args.knobs:
        return knob_effects(args)
    import torch

    lines = [
        "# Training throughput at the paper's settings",
        "",
        f"Command: `python -m benchmarks.tools.throughput --frames {args.frames} --repeats {args.repeats} "
        f"--threads {' '.join(map(str, args.threads))} --envs {' '.join(args.envs)}"
        f"{' --no-sb3' if args.no_sb3 else ''}{'' if args.baseline is None else f' --baseline {args.baseline}'}"
        f"{'' if args.out == OUT else f' --out {args.out}'}`",
        f"Machine: {platform.processor() or platform.machine()}, {cpu_model()}; torch {torch.__version__}, "
        f"python {platform.python_version()}; commit {git_commit()}.",
        f"Each number: median of {args.repeats} runs of {args.frames} frames (256 warm-up frames without updates "
        "included), each run a fresh process; implementations interleaved. SB3 runs DQN (no dueling, "
        "epsilon-greedy, no novelty) on the extrinsic reward only.",
        "",
    ]
    if args.baseline is not None:
        lines += [f"Baseline: our loop at commit {git_commit(args.baseline)} ({args.baseline}), in the same "
                  "interleaving; ours/baseline > 1 means this commit is faster.", ""]
    for threads in args.threads:
        gflops = matmul_gflops(threads)
        lines += [f"## {threads} torch thread(s); fp32 256x512x256 matmul: {gflops:.1f} GFLOP/s", "",
                  "| env | reward | ours fps | plain fps | ours/plain | SB3 fps | ours/SB3 | MFLOP/frame "
                  "| ours GFLOP/s | peak RSS ours / plain MB |" + (" baseline fps | ours/baseline |" if args.baseline else ""),
                  "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if args.baseline else "")]
        for env_id in args.envs:
            for intrinsic in (True, False):
                impls = (["ours", "plain"] + ([] if args.no_sb3 or intrinsic else ["sb3"])
                         + ([] if args.baseline is None else ["baseline"]))
                runs = {impl: [] for impl in impls}
                for _ in range(args.repeats):
                    for impl in impls:
                        runs[impl].append(measure(impl, env_id, args.frames, intrinsic, threads,
                                                  baseline=args.baseline))
                fps = {impl: statistics.median(r["fps"] for r in rs) for impl, rs in runs.items()}
                rss = {impl: max(r["rss_mb"] for r in rs) for impl, rs in runs.items()}
                flops = update_flops(*SIZES[env_id], intrinsic)
                sb3 = f"{fps['sb3']:.1f} | {fps['ours'] / fps['sb3']:.2f}" if "sb3" in fps else "– | –"
                row = (f"| {env_id} | {'intrinsic' if intrinsic else 'extrinsic'} | {fps['ours']:.1f} | "
                       f"{fps['plain']:.1f} | {fps['ours'] / fps['plain']:.2f} | {sb3} | {flops / 1e6:.0f} | "
                       f"{flops * fps['ours'] / 1e9:.1f} | {rss['ours']:.0f} / {rss['plain']:.0f} |")
                if "baseline" in fps:
                    row += f" {fps['baseline']:.1f} | {fps['ours'] / fps['baseline']:.2f} |"
                print(row, flush=True)
                lines.append(row)
        lines.append("")
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


#: Speed knobs that keep the maths (or say where they do not).
KNOBS = {
    "defaults (fused Adam, 1 frame per batch)": (),
    "perf.fused_adam=false": ("perf.fused_adam=false",),
    "perf.precision=bf16 (autocast of the networks in the updates; not bit-identical)": ("perf.precision=bf16",),
    "perf.precision=bf16_large (bf16 matmuls in the 512x256 layer, on batches; not bit-identical)":
        ("perf.precision=bf16_large",),
    "collector.frames_per_batch=8 (8 updates per batch: same update ratio, policy refreshed every 8 frames)":
        ("collector.frames_per_batch=8",),
    "perf.compile=true (torch.compile of the Q-network and the detector; compile time included)":
        ("perf.compile=true",),
}


def knob_effects(args: argparse.Namespace) -> None:
    """Frames/s of our loop with each knob, interleaved, as a ratio to the defaults."""
    out = args.out if args.out != OUT else OUT.with_name("throughput_knobs.md")
    fp32, bf16 = matmul_gflops(1), matmul_gflops(1, "bfloat16")
    lines = ["# Effect of each speed knob on our loop (intrinsic reward, update timing)", "",
             f"Command: `python -m benchmarks.tools.throughput --knobs --frames {args.frames} --repeats {args.repeats} "
             f"--envs {' '.join(args.envs)}`; {cpu_model()}; commit {git_commit()}; 1 torch thread; "
             f"median of {args.repeats}, interleaved. A 256x512x256 matmul: {fp32:.0f} GFLOP/s in fp32, "
             f"{bf16:.0f} in bf16 ({bf16 / fp32:.1f}x).",
             "", "| env | knob | fps | ratio to defaults |", "|---|---|---|---|"]
    for env_id in args.envs:
        runs = {name: [] for name in KNOBS}
        for _ in range(args.repeats):
            for name, knobs in KNOBS.items():
                runs[name].append(measure("ours", env_id, args.frames, True, 1, knobs)["fps"])
        base = statistics.median(runs[next(iter(KNOBS))])
        for name, values in runs.items():
            row = f"| {env_id} | {name} | {statistics.median(values):.1f} | {statistics.median(values) / base:.2f} |"
            print(row, flush=True)
            lines.append(row)
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
