"""Training throughput of the representation model, in one run.

  python benchmarks/bench_train.py [--batch 32] [--steps 10] [--collection logs/quick]

Forward + backward + Adam steps per second on this CPU (and on CUDA when
present), on synthetic tensors of the real shapes (half the samples aligned),
and through the real DataLoader when a collection is given; the time per epoch
of 100k states. Each as trained by default and with TrainConfig's speed options
(``channels_last``, then ``decode_aligned_only`` too), rounds interleaved.
"""

import argparse
import time

import torch

from vt_drake.learning.model import MultimodalModel
from vt_drake.learning.train import LossWeights, losses


def synthetic(batch, device):
    return {
        "image": torch.rand(batch, 3, 128, 128, device=device),
        "ft": torch.randn(batch, 32, 6, device=device),
        "proprio": torch.randn(batch, 13, device=device),
        "action": torch.randn(batch, 3, device=device),
        "flow": torch.randn(batch, 2, 128, 128, device=device),
        "flow_mask": torch.ones(batch, 128, 128, dtype=torch.bool, device=device),
        "contact": torch.randint(0, 2, (batch,), device=device).float(),
        "aligned": torch.randint(0, 2, (batch,), device=device).float(),
    }


VARIANTS = {  # name: (channels_last, decode_aligned_only)
    "default": (False, False),
    "channels_last": (True, False),
    "channels_last + decode_aligned_only": (True, True),
}


def steps_per_second(model, batches, device, channels_last=False, aligned_only=False):
    """Samples per second of training steps, as learning.train runs them with those options."""
    layout = torch.channels_last if channels_last else torch.contiguous_format
    model = model.to(memory_format=layout)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    start, samples = None, 0
    for i, batch in enumerate(batches):
        batch = {k: v.to(device) for k, v in batch.items()}
        rows = batch["aligned"] > 0.5 if aligned_only else None
        image = batch["image"].contiguous(memory_format=layout)
        total, _ = losses(model(image, batch["ft"], batch["proprio"], batch["action"], rows), batch, LossWeights())
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        if i == 0:
            start = time.perf_counter()  # the first step warms up
        else:
            samples += len(batch["image"])
    return samples / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--collection")
    args = parser.parse_args()
    devices = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
    print(f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads, batch {args.batch}")
    sources = {f"{device.type} (synthetic)": device for device in devices}
    if args.collection:
        from itertools import islice

        from vt_drake.dataset.training import make_loader

        loader = make_loader(args.collection, "train", args.batch)
        sources["cpu, real DataLoader"] = torch.device("cpu")
    rates = {(source, name): [] for source in sources for name in VARIANTS}
    for _ in range(args.rounds):
        for (source, name), times in rates.items():
            device = sources[source]
            torch.manual_seed(0)
            if source == "cpu, real DataLoader":
                batches = islice(loader, args.steps + 1)
            else:
                batches = (synthetic(args.batch, device) for _ in range(args.steps + 1))
            times.append(steps_per_second(MultimodalModel().to(device), batches, device, *VARIANTS[name]))
    for source in sources:
        base = max(rates[(source, "default")])
        for name in VARIANTS:
            rate = max(rates[(source, name)])  # the best round: the least disturbed by the machine
            print(
                f"{source:22s} {name:36s} {rate:6.0f} samples/s  x{rate / base:.2f}  "
                f"(an epoch of 100k states in {100_000 / rate / 60:.1f} min)"
            )
    if args.collection:
        aligned = [float(b["aligned"].mean()) for b in islice(loader, args.steps)]
        print(f"aligned share of the collection's training batches: {sum(aligned) / len(aligned):.2f}")


if __name__ == "__main__":
    main()
