#!/usr/bin/env python3
"""Seed 001's body-angle or gender CNN in PyTorch, trained on a bodyscan dataset through bodyscan_dataset.

The same network and training as `bodyscan train` (README: "Estimators and evaluation"), for users who
take bodyscan's data into their own training code:

    python3 -m pip install ./python torch
    cargo run --release -- generate datasets/seed001_body_angle_gender.toml -o data/seed001 --samples 20000
    python3 python/examples/train_seed001_torch.py data/seed001 --target angle --epochs 8

Network: two 3x3 "same" convolutions with ReLU, each followed by 2x2 max pooling, batch norm and dropout
0.2; a fully connected layer (ReLU, batch norm, dropout); a linear output. Sizes 64/96/96 (angle) or
32/64/128 (gender). The angle network predicts (sin, cos) with the MSE loss and its estimate is atan2;
the gender network gives (female, male) logits with the cross-entropy. Adam (lr 1e-3), batches of 512,
early stopping on the validation split (other people) after 10 epochs without a better loss.

The weights, the shuffling and dropout follow torch's own generator (seeded with --seed), so the numbers
are close to bodyscan's but not the same bits.
"""
import argparse
import math

import numpy as np

from bodyscan_dataset import open_dataset


def load_split(path, split, target):
    """The split's depth images as (N, 1, H, W) float32 and targets: angle (rad) or 1 = male."""
    images, targets = [], []
    for sample in open_dataset(path, split=split):
        if sample.depth_image is None:
            raise SystemExit(f"{path}: no depth images; set depth_image = true under [outputs] in the spec")
        images.append(sample.depth_image)
        label = sample.labels
        targets.append(label["body_angle_rad"] if target == "angle" else float(label["sex"] == "male"))
    return np.stack(images)[:, None].astype(np.float32), np.asarray(targets, dtype=np.float32)


def network(torch, target, height, width):
    nn = torch.nn
    conv1, conv2, dense = (64, 96, 96) if target == "angle" else (32, 64, 128)
    return nn.Sequential(
        nn.Conv2d(1, conv1, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
        nn.BatchNorm2d(conv1, eps=1e-3, momentum=0.1), nn.Dropout(0.2),
        nn.Conv2d(conv1, conv2, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
        nn.BatchNorm2d(conv2, eps=1e-3, momentum=0.1), nn.Dropout(0.2),
        nn.Flatten(),
        nn.Linear(conv2 * (height // 4) * (width // 4), dense), nn.ReLU(),
        nn.BatchNorm1d(dense, eps=1e-3, momentum=0.1), nn.Dropout(0.2),
        nn.Linear(dense, 2),
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset")
    parser.add_argument("--target", choices=["angle", "gender"], default="angle")
    parser.add_argument("--epochs", type=int, default=200)
    parser.add_argument("--patience", type=int, default=10)
    parser.add_argument("--batch-size", type=int, default=512)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    import torch  # only here: the data loading above needs numpy alone

    torch.manual_seed(args.seed)
    data = {s: load_split(args.dataset, s, args.target) for s in ("train", "val", "test")}
    _, _, height, width = data["train"][0].shape
    model = network(torch, args.target, height, width)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3, eps=1e-7)

    def loss_of(out, y):
        if args.target == "angle":
            return torch.nn.functional.mse_loss(out, torch.stack((torch.sin(y), torch.cos(y)), 1))
        return torch.nn.functional.cross_entropy(out, y.long())

    def score(split):
        """Loss and metric (MAE in degrees, or accuracy) of a split, dropout off."""
        x, y = (torch.from_numpy(a) for a in data[split])
        model.eval()
        with torch.no_grad():
            out = model(x)
            loss = loss_of(out, y).item()
            if args.target == "angle":
                error = torch.atan2(out[:, 0], out[:, 1]) - y
                error = torch.remainder(error + math.pi, 2 * math.pi) - math.pi
                metric = error.abs().mean().item() * 180 / math.pi
            else:
                metric = (out.argmax(1) == y.long()).float().mean().item()
        return loss, metric

    x_train, y_train = (torch.from_numpy(a) for a in data["train"])
    best, best_state, waited = math.inf, None, 0
    for epoch in range(1, args.epochs + 1):
        model.train()
        order = torch.randperm(len(x_train))
        for start in range(0, len(order) - 1, args.batch_size):
            ids = order[start:start + args.batch_size]
            if len(ids) < 2:  # batch norm needs two examples
                continue
            optimiser.zero_grad()
            loss = loss_of(model(x_train[ids]), y_train[ids])
            loss.backward()
            optimiser.step()
        val_loss, val_metric = score("val")
        print(f"epoch {epoch}: val loss {val_loss:.4f}, val {'MAE (deg)' if args.target == 'angle' else 'accuracy'} {val_metric:.3f}")
        if val_loss < best:
            best, waited = val_loss, 0
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
        else:
            waited += 1
            if waited >= args.patience:
                break
    model.load_state_dict(best_state)
    test_loss, test_metric = score("test")
    what = "body-angle MAE (deg)" if args.target == "angle" else "gender accuracy"
    print(f"test ({len(data['test'][1])} samples of unseen people): {what} {test_metric:.3f}")


if __name__ == "__main__":
    main()
