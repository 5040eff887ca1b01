"""Train the text-motion retrieval evaluator (our TMR stand-in) on the text-to-motion train clips.

    python -m training.stages.retrieval --out skill_library/text_to_motion/evaluator

Data: the library's text-to-motion set (:func:`~skill_library.text_to_motion.retrieval.t2m_entries`:
captioned clips of 2 s to 9 s), train split for training. Each sample of an epoch is one train
clip with one of its captions drawn at random and a random crop of its motion (a fraction
``crop_min``..1 of its length, at least ``min_crop_seconds``), featurised by
:func:`~skill_library.text_to_motion.retrieval.motion_features`. The captions are embedded once by
the frozen all-MiniLM-L6-v2 (:class:`TextEncoder`, with an embedding cache under ``.cache/``).

Loss: symmetric InfoNCE with a learned temperature (initial 0.07); off-diagonal pairs whose
captions are near-identical (frozen-embedding cosine >= ``negative_filter``) are not used as
negatives, as TMR filters them. Adam with a cosine learning-rate decay.

Evaluation: the TEST clips' ground-truth motion, each with its FIRST caption (reproducible), under
the HumanML3D protocol (:func:`retrieval_metrics`, batches of 32, seed 0, plus the mean over 20
shuffles); the train clips (first caption) too, to show the fit. Weights and manifest are written
atomically to ``--out``; the metrics to ``--results``.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import platform
import random
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import torch

from hetskills_runtime.motion.library import Manifest, MotionLibrary
from skill_library.text_to_motion.retrieval import (
    FEATURE_FPS,
    RetrievalConfig,
    RetrievalModel,
    _atomic_write,
    motion_features,
    resample,
    retrieval_metrics,
    retrieval_metrics_repeated,
    save_evaluator,
    t2m_entries,
)
from skill_library.text_to_motion.text_encoder import TextEncoder

ROOT = Path(__file__).resolve().parents[2]
# How the default budget was chosen, without looking at the test split.
DEVELOPMENT_RUN = ("steps=800 was chosen from a development run that held out 15% of the train clips (168 of 1122, "
                   "seed 1234; --val-fraction 0.15 --steps 1000): held-out R@1 (mean of 5 shuffles) 0.63 at 200 steps, 0.73 at "
                   "400, 0.69 at 600, 0.72 at 800, 0.71 at 1000 (20-shuffle mean at 1000: 0.71, R@5 0.97), while the training "
                   "fit kept rising (train R@1 0.90 at 1000): a plateau from ~400 steps. The test split was not used to choose "
                   "anything.")


@dataclass
class TrainConfig:
    library: str = ".cache/library"
    steps: int = 800
    batch_size: int = 64
    lr: float = 3e-4
    lr_final_fraction: float = 0.1
    warmup_steps: int = 50
    crop_min: float = 0.8
    min_crop_seconds: float = 2.0
    negative_filter: float = 0.9  # frozen text cosine at or above which a pair is not a negative (>1: off)
    seed: int = 0
    threads: int = 1
    max_minutes: float = 10.0  # wall-clock cap on the optimisation (stops early, recorded)
    val_fraction: float = 0.0  # > 0: hold this fraction of the train clips out (development runs)
    text_cache: str = ".cache/retrieval_text_embeddings.safetensors"
    log_every: int = 50


def _load_clips(library: str, entries) -> list[torch.Tensor]:
    """Each clip's body positions (T, 24, 3) resampled to the feature rate."""
    lib = MotionLibrary(library, clip_ids=[e.id for e in entries])
    out = []
    for i in range(len(lib)):
        n, fps = int(lib.num_frames[i]), float(lib.fps[i])
        body_pos = lib.state([i] * n, torch.arange(n, dtype=torch.float64) / fps).body_pos.double()
        out.append(resample(body_pos, fps, FEATURE_FPS).float())
    return out


def _crop(body_pos: torch.Tensor, cfg: TrainConfig, rng: random.Random) -> torch.Tensor:
    n = body_pos.shape[0]
    shortest = max(min(n, int(round(cfg.min_crop_seconds * FEATURE_FPS)) + 1), int(math.ceil(cfg.crop_min * n)))
    length = rng.randint(min(shortest, n), n)
    start = rng.randint(0, n - length)
    return body_pos[start:start + length]


def _mix(entries) -> str:
    counts: dict[str, int] = {}
    for e in entries:
        counts[e.dataset] = counts.get(e.dataset, 0) + 1
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))


def _shared(test, train) -> int:
    sources, takes = {e.source for e in train}, {e.take for e in train if e.take}
    return sum(e.source in sources or (e.take is not None and e.take in takes) for e in test)


def build_notes(train_entries, test_entries) -> list[str]:
    """The notes written with the metrics (the first is also in the evaluator manifest, with the last three)."""
    n = len(test_entries)
    full, left = n // 32, n % 32
    train_captions = {c for t in train_entries for c in t.captions}
    return [
        "Our own small TMR-style evaluator, trained here on this repository's motion library; the pretrained TMR of the paper "
        "could not be downloaded. Scores are not comparable with published TMR numbers.",
        "Ground truth: each TEST clip's reference motion against its first caption, HumanML3D protocol (shuffle, batches of 32 "
        f"candidates, motion-to-text ranking by cosine). {n} test clips give {full} full batches ({32 * full} pairs) per "
        f"shuffle; the last incomplete batch ({left} pairs) is dropped, so 'repeated' averages 20 shuffles (seeds 0-19) to "
        "use every clip.",
        "Ties count against the match (rank = 1 + other texts scoring >= the true one). MedR is the per-batch median rank "
        "averaged over batches; MedR_pooled the median over all pairs.",
        "Many captions are near-duplicates across clips and styles ('a person waves', 'a person waves happily', the same action "
        "by 'a man' / 'a woman'), and a batch of 32 often holds several clips of the same action; this caps R@1 well below 1 "
        "even for a perfect motion encoder. caption_statistics quantifies it (paraphrase_retrieval: a clip's second caption "
        "retrieving its first with raw MiniLM embeddings, a text-only reference).",
        f"Clips per dataset, test: {_mix(test_entries)}; train: {_mix(train_entries)}. test.by_group gives the scores per "
        "dataset: the long multi-action compositions (e.g. 'gets down on the ground, stands up, turns left ...') are the "
        f"hardest to tell apart. Test clips sharing a source file or take with a train clip: {_shared(test_entries, train_entries)}; "
        f"test first captions that also occur verbatim among train captions: "
        f"{sum(e.captions[0] in train_captions for e in test_entries)} (the same action and style in another take).",
        DEVELOPMENT_RUN,
    ]


def evaluate(model: RetrievalModel, clips: list[torch.Tensor], text: torch.Tensor, repeats: int = 20,
             groups: list[str] | None = None) -> dict:
    """Metrics of full clips against their (first-caption) embeddings: seed 0 and over ``repeats`` shuffles.

    With ``groups`` (a label per clip, e.g. its dataset), also R@1/R@5/mean rank per label, pooled over the
    pairs of all ``repeats`` shuffles (each pair still ranked among the 32 texts of its own batch).
    """
    model.eval()
    with torch.no_grad():
        m = torch.cat([model.encode_motion([motion_features(c, FEATURE_FPS) for c in clips[i:i + 64]])
                       for i in range(0, len(clips), 64)])
        t = model.encode_text(text)
    model.train()
    out = {"seed0": retrieval_metrics(m, t, 32, 0), "repeated": retrieval_metrics_repeated(m, t, repeats, 32, 0)}
    if groups is not None:
        pooled: dict[str, list[int]] = {}
        for seed in range(repeats):
            run = retrieval_metrics(m, t, 32, seed, return_ranks=True)
            for i, r in zip(run["pairs"], run["ranks"]):
                pooled.setdefault(groups[i], []).append(r)
        out["by_group"] = {g: {"clips": groups.count(g), "R@1": sum(r <= 1 for r in v) / len(v), "R@5": sum(r <= 5 for r in v) / len(v),
                               "mean_rank": sum(v) / len(v)} for g, v in sorted(pooled.items())}
    return out


def caption_statistics(first: torch.Tensor, second: torch.Tensor) -> dict:
    """How distinguishable the captions are: nearest other first caption, and paraphrase retrieval.

    ``paraphrase_retrieval`` uses each clip's second caption (raw MiniLM) as the query for its first
    caption under the same protocol: a text-only reference for how much the captions alone separate.
    """
    sim = first @ first.T
    sim.fill_diagonal_(-1.0)
    nearest = sim.max(1).values
    return {"nearest_other_caption_cosine_median": float(nearest.median()),
            "fraction_with_other_caption_cosine_ge_0.9": float((nearest >= 0.9).float().mean()),
            "fraction_with_other_caption_cosine_ge_0.8": float((nearest >= 0.8).float().mean()),
            "paraphrase_retrieval_seed0": retrieval_metrics(second, first, 32, 0)}


def train(cfg: TrainConfig, out: Path, results: Path | None) -> dict:
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = random.Random(cfg.seed)
    manifest_file = Path(cfg.library) / "manifest.json"
    manifest_sha = hashlib.sha256(manifest_file.read_bytes()).hexdigest()
    manifest = Manifest.read(cfg.library)
    train_entries, test_entries = t2m_entries(manifest, "train"), t2m_entries(manifest, "test")
    val_entries: list = []
    if cfg.val_fraction > 0:
        shuffled = train_entries[:]
        random.Random(1234).shuffle(shuffled)
        k = int(round(cfg.val_fraction * len(shuffled)))
        val_entries, train_entries = shuffled[:k], shuffled[k:]
    t0 = time.time()
    train_clips = _load_clips(cfg.library, train_entries)
    test_clips = _load_clips(cfg.library, test_entries)
    val_clips = _load_clips(cfg.library, val_entries) if val_entries else []

    encoder = TextEncoder()
    cache = ROOT / cfg.text_cache if not os.path.isabs(cfg.text_cache) else Path(cfg.text_cache)
    sentences = sorted({c for e in train_entries + test_entries + val_entries for c in e.captions})
    table = dict(zip(sentences, encoder.encode_cached(sentences, cache=cache)))
    train_caps = [torch.stack([table[c] for c in e.captions]) for e in train_entries]
    first = lambda entries: torch.stack([table[e.captions[0]] for e in entries])  # noqa: E731
    second = lambda entries: torch.stack([table[e.captions[1 % len(e.captions)]] for e in entries])  # noqa: E731
    prep_s = time.time() - t0
    print(f"data: {len(train_clips)} train / {len(val_clips)} val / {len(test_clips)} test clips, "
          f"{len(sentences)} captions, {prep_s:.1f} s", flush=True)

    model = RetrievalModel(RetrievalConfig())
    model.set_feature_stats(torch.cat([motion_features(c, FEATURE_FPS) for c in train_clips]))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)

    def lr_at(step: int) -> float:
        if step < cfg.warmup_steps:
            return cfg.lr * (step + 1) / cfg.warmup_steps
        p = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
        return cfg.lr * (cfg.lr_final_fraction + (1 - cfg.lr_final_fraction) * 0.5 * (1 + math.cos(math.pi * p)))

    order: list[int] = []
    losses, log = [], []
    t_train = time.time()
    step = 0
    stopped_early = False
    model.train()
    while step < cfg.steps:
        if (time.time() - t_train) / 60 > cfg.max_minutes:
            stopped_early = True
            break
        if len(order) < cfg.batch_size:
            fresh = list(range(len(train_clips)))
            rng.shuffle(fresh)
            order = fresh  # an epoch: every clip once, the remainder of the last one dropped
        batch, order = order[:cfg.batch_size], order[cfg.batch_size:]
        feats = [motion_features(_crop(train_clips[i], cfg, rng), FEATURE_FPS) for i in batch]
        raw = torch.stack([train_caps[i][rng.randrange(len(train_caps[i]))] for i in batch])
        same = (raw @ raw.T) >= cfg.negative_filter
        for g in opt.param_groups:
            g["lr"] = lr_at(step)
        loss = model.contrastive_loss(model.encode_motion(feats), model.encode_text(raw), same)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        losses.append(float(loss.detach()))
        step += 1
        if step % cfg.log_every == 0 or step == cfg.steps:
            mean = sum(losses[-cfg.log_every:]) / len(losses[-cfg.log_every:])
            row = {"step": step, "loss": round(mean, 4), "temperature": round(float(model.logit_scale.detach().exp().reciprocal()), 4),
                   "seconds": round(time.time() - t_train, 1)}
            if val_clips and (step % (cfg.log_every * 4) == 0 or step == cfg.steps):
                row["val_R@1"] = round(evaluate(model, val_clips, first(val_entries), 5)["repeated"]["R@1"]["mean"], 3)
            log.append(row)
            print(json.dumps(row), flush=True)
    train_s = time.time() - t_train

    test = evaluate(model, test_clips, first(test_entries), groups=[e.dataset for e in test_entries])
    fit = evaluate(model, train_clips, first(train_entries))
    val = evaluate(model, val_clips, first(val_entries)) if len(val_clips) >= 32 else None
    machine = {"host_cpu": platform.processor() or platform.machine(), "cpus": os.cpu_count(), "torch_threads": cfg.threads,
               "device": "cpu", "torch": torch.__version__, "python": platform.python_version()}
    model.eval()
    chance = {"R@1": 1 / 32, "R@2": 2 / 32, "R@3": 3 / 32, "R@5": 5 / 32, "MedR": 16.5}
    budget = {"steps": step, "epochs": round(step * cfg.batch_size / len(train_clips), 1), "train_seconds": round(train_s, 1),
              "prep_seconds": round(prep_s, 1), "stopped_early_by_max_minutes": stopped_early, "machine": machine,
              "config": dataclasses.asdict(cfg)}
    changed = hashlib.sha256(manifest_file.read_bytes()).hexdigest() != manifest_sha
    if changed:
        print(f"warning: {manifest_file} changed during training (rebuilt?): rerun on the settled library", flush=True)
    data = {"library": cfg.library, "library_manifest_sha256": manifest_sha, "library_changed_during_training": changed,
            "selection": "captioned clips with 2 s <= duration <= 9 s",
            "train_clips": len(train_entries), "val_clips": len(val_entries), "test_clips": len(test_entries),
            "train_captions": sum(len(e.captions) for e in train_entries),
            "train_clip_ids": [e.id for e in train_entries], "test_clip_ids": [e.id for e in test_entries]}
    headline = {k: test["seed0"][k] for k in ("R@1", "R@2", "R@3", "R@5", "MedR")}
    notes = build_notes(train_entries, test_entries)
    summary = {"what": "text-to-motion retrieval evaluator (TMR stand-in), ground-truth retrieval on the test clips",
               "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "ground_truth_test": headline, "chance": chance, "test": test, "train_fit": fit,
               "val": val, "caption_statistics": caption_statistics(first(test_entries), second(test_entries)),
               "training": budget, "training_log": log, "data": {k: v for k, v in data.items() if not k.endswith("_ids")},
               "notes": notes}
    n_params = sum(p.numel() for p in model.parameters())
    summary["model"] = {"parameters": n_params, "config": dataclasses.asdict(model.config)}
    path = save_evaluator(out, model, {"name": "t2m-retrieval-evaluator", "data": data, "training": budget,
                                       "metrics": {"ground_truth_test": headline, "test_repeated": test["repeated"]},
                                       "parameters": n_params, "notes": notes[:1] + notes[3:],
                                       "created": summary["created"]})
    summary["weights"] = {"path": str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path),
                          "weights_sha256": json.loads(path.with_suffix(".json").read_text())["weights_sha256"]}
    if results is not None:
        _atomic_write(results, (json.dumps(summary, indent=1) + "\n").encode())
    print(json.dumps({"ground_truth_test": headline, "test_repeated_R@1": test["repeated"]["R@1"],
                      "train_fit_R@1": fit["seed0"]["R@1"], "val": val and val["repeated"]["R@1"],
                      "steps": step, "train_seconds": round(train_s, 1), "parameters": n_params}), flush=True)
    return summary


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("skill_library/text_to_motion/evaluator"))
    p.add_argument("--results", type=Path, default=Path("docs/results/t2m/retrieval_evaluator.json"),
                   help="metrics JSON ('-' to skip)")
    for f in dataclasses.fields(TrainConfig):
        p.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=f.default)
    args = p.parse_args(argv)
    cfg = TrainConfig(**{f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig)})
    train(cfg, args.out, None if str(args.results) == "-" else args.results)


if __name__ == "__main__":
    main()
