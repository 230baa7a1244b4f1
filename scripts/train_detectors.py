#!/usr/bin/env python3
"""Trains RCV's two 2D detectors (thesis 5.3.2) on simulated data and exports them
to ONNX in the YOLOv8 layout ([1, 4 + C, N]) for `handover detect --detector onnx`.

1. Make the data (YOLO format) with the handover binary:

       handover dataset sim --scenes 500 --seed 20000 --out DATA/sim
       handover dataset sim --scenes 1500 --seed 20500 --val-every 0 --out DATA/sim_extra
       handover dataset sim --scenes 200 --seed 60000 --val-every 1 --out DATA/test

   DATA/sim/{camera,pseudo_view}/ are the training sets (every 5th scene held
   out for validation during training); DATA/sim_extra/ adds training images
   (--extra-train); DATA/test/ comes from other seeds and is used only for the
   accuracy reported in the model card.

2. Install the training packages into a virtual environment outside the
   repository (torch and ultralytics from PyPI, several GB):

       python3 -m venv ~/.cache/handover/train-venv
       ~/.cache/handover/train-venv/bin/pip install ultralytics==8.4.190 onnx==1.23.2 onnxruntime==1.31.1

3. Train (CPU, one thread per detector, seeded; the two can run side by side).
   The shipped camera model was trained in two stages, the second continuing
   from the first's weights (--init) with the extra camera images; the
   pseudo-view model in three, the third on pseudo-views labelled by each
   object's silhouette (the labelling `handover dataset sim` does now; the
   first two stages had the projected 3D box) with 500 extra scenes
   (DATA/sim_extra_500: `dataset sim --scenes 500 --seed 20500 --val-every 0`):

       PY=~/.cache/handover/train-venv/bin/python
       $PY scripts/train_detectors.py --data DATA --work RUNS1 --scale 0.5 --out models
       $PY scripts/train_detectors.py --data DATA --work RUNS2 --init RUNS1 --only pseudo_view --minutes 85 --out models
       $PY scripts/train_detectors.py --data DATA --work RUNS2 --init RUNS1 --only camera --minutes 95 \
           --cache --extra-train DATA/sim_extra --out models
       $PY scripts/train_detectors.py --data DATA --work RUNS3 --init RUNS2 --only pseudo_view --minutes 75 \
           --cache --extra-train DATA/sim_extra_500 --out models

   models/training_report.json records each run (data, epochs, time, held-out
   accuracy through PyTorch and through ONNX Runtime).

The architecture is built from a YAML written here (a width-reduced YOLOv8), not
from downloaded weights, and everything runs offline: this script sets
YOLO_OFFLINE, turns off ultralytics' auto-install, settings sync and plots (which
would fetch fonts), and exports without onnxslim.
"""

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

# Offline and single-threaded before torch or ultralytics are imported.
os.environ.setdefault("YOLO_OFFLINE", "1")
os.environ.setdefault("YOLO_AUTOINSTALL", "False")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(var, "1")

# A YOLOv8 with an extra width scale for a CPU-sized model; the layer graph is YOLOv8's.
ARCHITECTURE = """\
nc: {nc}
scales:
  t: [0.33, {width}, 512]
backbone:
  - [-1, 1, Conv, [64, 3, 2]]
  - [-1, 1, Conv, [128, 3, 2]]
  - [-1, 3, C2f, [128, True]]
  - [-1, 1, Conv, [256, 3, 2]]
  - [-1, 6, C2f, [256, True]]
  - [-1, 1, Conv, [512, 3, 2]]
  - [-1, 6, C2f, [512, True]]
  - [-1, 1, Conv, [1024, 3, 2]]
  - [-1, 3, C2f, [1024, True]]
  - [-1, 1, SPPF, [1024, 5]]
head:
  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 6], 1, Concat, [1]]
  - [-1, 3, C2f, [512]]
  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 4], 1, Concat, [1]]
  - [-1, 3, C2f, [256]]
  - [-1, 1, Conv, [256, 3, 2]]
  - [[-1, 12], 1, Concat, [1]]
  - [-1, 3, C2f, [512]]
  - [-1, 1, Conv, [512, 3, 2]]
  - [[-1, 9], 1, Concat, [1]]
  - [-1, 3, C2f, [1024]]
  - [[15, 18, 21], 1, Detect, [nc]]
"""

# What each detector sees: camera images (640x480 renders) and RCV's pseudo-views (160 px).
DETECTORS = {
    "camera": {"imgsz": 320, "width": 0.1875, "batch": 16, "minutes": 22.0},
    "pseudo_view": {"imgsz": 160, "width": 0.1875, "batch": 32, "minutes": 16.0},
}


def read_classes(dataset: Path):
    return [line.strip() for line in (dataset / "classes.txt").read_text().splitlines() if line.strip()]


def count(dataset: Path, split: str):
    labels = list((dataset / "labels" / split).glob("*.txt"))
    boxes = sum(len([l for l in p.read_text().splitlines() if l.strip()]) for p in labels)
    return len(labels), boxes


def training_data_yaml(train_set: Path, extra_sets, out: Path) -> Path:
    """The dataset's data.yaml, with the training images of `extra_sets` added to its train split."""
    if not extra_sets:
        return train_set / "data.yaml"
    names = read_classes(train_set)
    for extra in extra_sets:
        if read_classes(extra) != names:
            raise SystemExit(f"{extra}: its classes differ from {train_set}'s")
    train = [str((train_set / "images" / "train").resolve())] + [str((e / "images" / "train").resolve()) for e in extra_sets]
    lines = [f"path: {train_set.resolve()}", "train:"] + [f"  - {t}" for t in train] + ["val: images/val", "names:"]
    lines += [f"  {i}: {n}" for i, n in enumerate(names)]
    out.write_text("\n".join(lines) + "\n")
    return out


def epochs_run(run_dir: Path):
    """Epochs in ultralytics' results.csv (the final weights no longer record it)."""
    results = run_dir / "results.csv"
    return max(0, len(results.read_text().splitlines()) - 1) if results.exists() else None


def metrics_of(result):
    box = result.box
    return {"mAP50": float(box.map50), "mAP50_95": float(box.map), "precision": float(box.mp), "recall": float(box.mr)}


def per_class_ap50(result, names):
    out = {}
    for i, c in enumerate(result.box.ap_class_index):
        out[names[int(c)]] = round(float(result.box.ap50[i]), 3)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, required=True, help="folder with sim/ and test/ from `handover dataset sim`")
    parser.add_argument("--out", type=Path, default=Path("models"))
    parser.add_argument("--work", type=Path, default=Path("target/train_detectors"), help="ultralytics' run folder")
    parser.add_argument("--only", choices=sorted(DETECTORS), help="train only this detector")
    parser.add_argument("--minutes", type=float, help="training time per detector (overrides the defaults)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--init",
        type=Path,
        help="continue from earlier weights: DIR/<detector>/weights/last.pt of a previous --work folder",
    )
    parser.add_argument(
        "--extra-train",
        type=Path,
        action="append",
        default=[],
        help="another `handover dataset sim` folder (made with --val-every 0) whose images join the training split",
    )
    parser.add_argument("--cache", action="store_true", help="keep the decoded training images in memory")
    parser.add_argument("--scale", type=float, default=0.25, help="random rescale augmentation (+/- fraction)")
    args = parser.parse_args()

    import torch

    torch.set_num_threads(1)
    from ultralytics import YOLO, settings

    settings.update({"sync": False})

    args.out.mkdir(parents=True, exist_ok=True)
    args.work.mkdir(parents=True, exist_ok=True)
    report = {}
    for name, spec in DETECTORS.items():
        if args.only and name != args.only:
            continue
        train_set, test_set = args.data / "sim" / name, args.data / "test" / name
        classes = read_classes(train_set)
        yaml_path = args.work / f"{name}_arch.yaml"
        yaml_path.write_text(ARCHITECTURE.format(nc=len(classes), width=spec["width"]))
        minutes = args.minutes or spec["minutes"]

        initial = args.init / name / "weights" / "last.pt" if args.init else None
        model = YOLO(str(initial), task="detect") if initial else YOLO(str(yaml_path), task="detect")
        start = time.time()
        data_yaml = training_data_yaml(train_set, [extra / name for extra in args.extra_train], args.work / f"{name}_data.yaml")
        model.train(
            data=str(data_yaml),
            cache="ram" if args.cache else False,
            imgsz=spec["imgsz"],
            batch=spec["batch"],
            epochs=1000,  # bounded by `time` below
            time=minutes / 60.0,
            device="cpu",
            workers=0,
            seed=args.seed,
            deterministic=True,
            pretrained=bool(initial),
            amp=False,
            plots=False,
            project=str(args.work.resolve()),
            name=name,
            exist_ok=True,
            verbose=False,
            # Synthetic images: no colour jitter on hue (classes differ by colour), no flips up-down.
            hsv_h=0.0,
            fliplr=0.5,
            mosaic=1.0,
            close_mosaic=2,
            # The camera looks from a fixed height: objects change size little, and small
            # ones (a pen, a lemon) vanish when shrunk by half.
            scale=args.scale,
            patience=1000,
        )
        train_seconds = time.time() - start
        best = args.work / name / "weights" / "best.pt"
        model = YOLO(str(best))
        test_yaml = test_set / "data.yaml"
        held_out = model.val(data=str(test_yaml), split="val", imgsz=spec["imgsz"], batch=16, device="cpu", plots=False, workers=0, verbose=False)

        exported = model.export(format="onnx", imgsz=spec["imgsz"], dynamic=True, simplify=False, opset=17, device="cpu")
        target = args.out / f"{name}.onnx"
        shutil.copyfile(exported, target)
        # The exported graph must also score the same held-out set through ONNX Runtime.
        onnx_model = YOLO(str(target), task="detect")
        held_out_onnx = onnx_model.val(data=str(test_yaml), split="val", imgsz=spec["imgsz"], batch=1, device="cpu", plots=False, workers=0, verbose=False)

        report[name] = {
            "classes": classes,
            "imgsz": spec["imgsz"],
            "width_multiple": spec["width"],
            "parameters": sum(p.numel() for p in model.model.parameters()),
            "train_images_boxes": [sum(n) for n in zip(*(count(d, "train") for d in [train_set] + [e / name for e in args.extra_train]))],
            "extra_training_sets": [str(e) for e in args.extra_train],
            "val_images_boxes": count(train_set, "val"),
            "test_images_boxes": count(test_set, "val"),
            "train_seconds": round(train_seconds),
            "continued_from": str(initial) if initial else None,
            "scale_augmentation": args.scale,
            "epochs_completed": epochs_run(args.work / name),
            "test_pt": metrics_of(held_out),
            "test_onnx": metrics_of(held_out_onnx),
            "test_per_class_ap50": per_class_ap50(held_out, model.names),
            "onnx_bytes": target.stat().st_size,
        }
        print(json.dumps({name: report[name]}, indent=1))
    summary = args.out / "training_report.json"
    previous = json.loads(summary.read_text()) if summary.exists() else {}
    previous.update(report)
    summary.write_text(json.dumps(previous, indent=1) + "\n")
    print(f"wrote {summary}")


if __name__ == "__main__":
    sys.exit(main())
