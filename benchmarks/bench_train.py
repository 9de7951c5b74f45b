"""Training throughput of the representation model, in one run.

  python benchmarks/bench_train.py [--batch 32] [--steps 10] [--collection logs/quick]

Forward + backward + Adam steps per second on this CPU (and on CUDA when
present), on synthetic tensors of the real shapes, and through the real
DataLoader when a collection is given; the time per epoch of 100k states.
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


def steps_per_second(model, batches, device):
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    start, samples = None, 0
    for i, batch in enumerate(batches):
        batch = {k: v.to(device) for k, v in batch.items()}
        total, _ = losses(model(batch["image"], batch["ft"], batch["proprio"], batch["action"]), batch, LossWeights())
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
    parser.add_argument("--collection")
    args = parser.parse_args()
    devices = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
    print(f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads, batch {args.batch}")
    for device in devices:
        torch.manual_seed(0)
        model = MultimodalModel().to(device)
        rate = steps_per_second(model, (synthetic(args.batch, device) for _ in range(args.steps + 1)), device)
        print(
            f"{device.type}: {rate:.0f} samples/s (synthetic): an epoch of 100k states in {100_000 / rate / 60:.1f} min"
        )
    if args.collection:
        from itertools import islice

        from vt_drake.dataset.training import make_loader

        loader = make_loader(args.collection, "train", args.batch)
        rate = steps_per_second(MultimodalModel(), islice(loader, args.steps + 1), torch.device("cpu"))
        print(f"cpu, real DataLoader: {rate:.0f} samples/s")


if __name__ == "__main__":
    main()
