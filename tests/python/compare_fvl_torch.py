"""Runs python/fvl_torch.py on inputs the C++ test wrote and prints how far its outputs are from
the C++ model's: compare_fvl_torch.py PYTHON_DIR CHECKPOINT NPZ [CHECKPOINT NPZ ...].

Each NPZ holds the inputs (past_boxes, image_size, past_flow, planned_ego, past_ego) and the C++
outputs (offsets: the model's normalised output; boxes: the predicted boxes in pixels; for a sampling
model samples, its K futures in pixels drawn with sample_seed). One line per checkpoint:
"<checkpoint> <name> <max |offsets difference|> <max |boxes difference| / (W, H, W, H)>
<max |samples difference| / (W, H, W, H), or -1 without samples>", in normalised image units.
"""
import sys

import numpy as np
import torch

sys.path.insert(0, sys.argv[1])
import fvl_torch  # noqa: E402

torch.set_num_threads(1)
args = sys.argv[2:]
for checkpoint, npz in zip(args[::2], args[1::2]):
    arrays = np.load(npz)
    t = {k: torch.from_numpy(arrays[k]) for k in arrays.files}
    model = fvl_torch.load(checkpoint)
    inputs = dict(past_flow=t.get("past_flow"), planned_ego=t.get("planned_ego"), past_ego=t.get("past_ego"))
    with torch.no_grad():
        offsets = model.offsets(t["past_boxes"], t["image_size"], **inputs)
        boxes = model(t["past_boxes"], t["image_size"], **inputs)
        # A sampling model's futures from fvl's seed (the NPZ's samples [K, B, delta, 4], sample_seed).
        d_samples = -1.0
        if "samples" in t:
            g = torch.Generator().manual_seed(int(t["sample_seed"].item()))
            samples = model.sample(t["past_boxes"], t["image_size"], t["samples"].shape[0], g, **inputs)
            d_samples = ((samples - t["samples"]).abs() / fvl_torch.box_scale(t["image_size"]).unsqueeze(0)).max().item()
    d_offsets = (offsets - t["offsets"]).abs().max().item()
    d_boxes = ((boxes - t["boxes"]).abs() / fvl_torch.box_scale(t["image_size"])).max().item()
    print(checkpoint, model.display_name(), f"{d_offsets:.3e}", f"{d_boxes:.3e}", f"{d_samples:.3e}", flush=True)
