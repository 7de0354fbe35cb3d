#!/usr/bin/python3
"""Writes the backbone parity fixtures in tests/fixtures/ (run by developers, not by CI).

Needs Debian's python3-torch and python3-torchvision (`bash scripts/setup.sh --dev`). transformers
is not installable here, so DINOv2 is re-implemented below line by line after Hugging Face's
Dinov2Model / Dinov2WithRegistersModel (embeddings -> pre-norm blocks -> final LayerNorm, position
embeddings resized with interpolate(size=grid, mode="bicubic", align_corners=False, antialias=True)
unless the grid equals the checkpoint's and the image is square). MobileNetV2 is torchvision's own.

Usage: /usr/bin/python3 scripts/make_fixtures.py [--shared ../shared]
"""
import argparse
import json
import math
import os
import struct
import sys

import numpy as np
import torch
import torch.nn.functional as F
import torchvision
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "tests", "fixtures")
MEAN = torch.tensor([0.485, 0.456, 0.406]).view(3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)


def write_safetensors(path, tensors, dtype="F32", metadata=None):
    """tensors: ordered dict name -> float32 numpy array."""
    header, blobs, off = {}, [], 0
    np_dtype = {"F32": np.float32, "F16": np.float16}[dtype]
    for name, a in tensors.items():
        b = np.ascontiguousarray(a.astype(np_dtype)).tobytes()
        header[name] = {"dtype": dtype, "shape": list(a.shape), "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    if metadata:
        header["__metadata__"] = metadata
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for b in blobs:
            f.write(b)


def write_npy(path, a):
    np.save(path, np.ascontiguousarray(a, dtype=np.float32))


def image_tensor(rgb_u8, mean=MEAN, std=STD):
    x = torch.from_numpy(rgb_u8).permute(2, 0, 1).float() / 255.0
    return ((x - mean) / std).unsqueeze(0)


def random_image(h, w, seed):
    rng = np.random.default_rng(seed)
    # Smooth structure plus noise, so patches differ like in real images.
    yy, xx = np.mgrid[0:h, 0:w]
    base = np.stack([np.sin(xx / 7.0 + c) * np.cos(yy / 11.0 - c) for c in range(3)], -1)
    img = 127 + 80 * base + rng.normal(0, 25, (h, w, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


# ---------------------------------------------------------------- DINOv2 (HF semantics)
def dinov2_weights(D, depth, mlp, grid, registers, seed):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s, scale=0.05: (torch.randn(*s, generator=g) * scale)
    t = {}
    t["embeddings.cls_token"] = r(1, 1, D, scale=1.0)
    t["embeddings.mask_token"] = torch.zeros(1, D)
    if registers:
        t["embeddings.register_tokens"] = r(1, registers, D, scale=1.0)
    t["embeddings.position_embeddings"] = r(1, 1 + grid * grid, D, scale=0.5)
    t["embeddings.patch_embeddings.projection.weight"] = r(D, 3, 14, 14, scale=0.02)
    t["embeddings.patch_embeddings.projection.bias"] = r(D, scale=0.1)
    for i in range(depth):
        p = f"encoder.layer.{i}."
        t[p + "norm1.weight"] = 1 + r(D, scale=0.1)
        t[p + "norm1.bias"] = r(D, scale=0.1)
        for n in ("query", "key", "value"):
            t[p + f"attention.attention.{n}.weight"] = r(D, D, scale=1 / math.sqrt(D))
            t[p + f"attention.attention.{n}.bias"] = r(D, scale=0.1)
        t[p + "attention.output.dense.weight"] = r(D, D, scale=1 / math.sqrt(D))
        t[p + "attention.output.dense.bias"] = r(D, scale=0.1)
        t[p + "layer_scale1.lambda1"] = 0.5 + torch.rand(D, generator=g)
        t[p + "norm2.weight"] = 1 + r(D, scale=0.1)
        t[p + "norm2.bias"] = r(D, scale=0.1)
        t[p + "mlp.fc1.weight"] = r(mlp, D, scale=1 / math.sqrt(D))
        t[p + "mlp.fc1.bias"] = r(mlp, scale=0.1)
        t[p + "mlp.fc2.weight"] = r(D, mlp, scale=1 / math.sqrt(mlp))
        t[p + "mlp.fc2.bias"] = r(D, scale=0.1)
        t[p + "layer_scale2.lambda1"] = 0.5 + torch.rand(D, generator=g)
    t["layernorm.weight"] = 1 + r(D, scale=0.1)
    t["layernorm.bias"] = r(D, scale=0.1)
    return t


def dinov2_forward(t, pixel_values, hidden_layer=None):
    """Returns last_hidden_state[0] (or hidden_states[hidden_layer][0])."""
    D = t["embeddings.cls_token"].shape[-1]
    heads = D // 64
    _, _, H, W = pixel_values.shape
    x = F.conv2d(pixel_values, t["embeddings.patch_embeddings.projection.weight"],
                 t["embeddings.patch_embeddings.projection.bias"], stride=14)
    x = x.flatten(2).transpose(1, 2)
    x = torch.cat([t["embeddings.cls_token"], x], 1)
    pos = t["embeddings.position_embeddings"]
    n_patch, n_pos = x.shape[1] - 1, pos.shape[1] - 1
    if not (n_patch == n_pos and H == W):
        s = int(n_pos ** 0.5)
        pp = pos[:, 1:].reshape(1, s, s, D).permute(0, 3, 1, 2)
        pp = F.interpolate(pp.float(), size=(H // 14, W // 14), mode="bicubic", align_corners=False, antialias=True)
        pp = pp.permute(0, 2, 3, 1).reshape(1, -1, D)
        pos = torch.cat([pos[:, :1], pp], 1)
    x = x + pos
    if "embeddings.register_tokens" in t:
        x = torch.cat([x[:, :1], t["embeddings.register_tokens"], x[:, 1:]], 1)
    hidden = [x]
    i = 0
    while f"encoder.layer.{i}.norm1.weight" in t:
        p = f"encoder.layer.{i}."
        h = F.layer_norm(x, (D,), t[p + "norm1.weight"], t[p + "norm1.bias"], eps=1e-6)
        q, k, v = (F.linear(h, t[p + f"attention.attention.{n}.weight"], t[p + f"attention.attention.{n}.bias"])
                   .view(1, -1, heads, 64).transpose(1, 2) for n in ("query", "key", "value"))
        a = torch.softmax(q @ k.transpose(-1, -2) * (64 ** -0.5), -1) @ v
        a = a.transpose(1, 2).reshape(1, -1, D)
        x = x + F.linear(a, t[p + "attention.output.dense.weight"], t[p + "attention.output.dense.bias"]) * t[p + "layer_scale1.lambda1"]
        h = F.layer_norm(x, (D,), t[p + "norm2.weight"], t[p + "norm2.bias"], eps=1e-6)
        m = F.linear(F.gelu(F.linear(h, t[p + "mlp.fc1.weight"], t[p + "mlp.fc1.bias"])), t[p + "mlp.fc2.weight"], t[p + "mlp.fc2.bias"])
        x = x + m * t[p + "layer_scale2.lambda1"]
        hidden.append(x)
        i += 1
    if hidden_layer is not None:
        return hidden[hidden_layer][0]
    return F.layer_norm(x, (D,), t["layernorm.weight"], t["layernorm.bias"], eps=1e-6)[0]


def make_dinov2():
    cases = [
        # name, registers, dtype, prefix
        ("dinov2_reg4", 4, "F32", ""),
        ("dinov2_noreg_f16", 0, "F16", "dinov2."),
    ]
    for name, R, dtype, prefix in cases:
        t = dinov2_weights(D=128, depth=2, mlp=256, grid=4, registers=R, seed=1 + R)
        if dtype == "F16":  # the reference sees exactly the rounded weights the C++ loads
            t = {k: v.half().float() for k, v in t.items()}
        write_safetensors(os.path.join(OUT, name + ".safetensors"),
                          {prefix + k: v.numpy() for k, v in t.items()}, dtype)
        for (h, w) in [(56, 56), (75, 90)]:  # the checkpoint's grid; a 5x6 grid that needs interpolation
            img = random_image(h, w, seed=h * w)
            write_npy(os.path.join(OUT, f"image_{h}x{w}.npy"), img)
            with torch.no_grad():
                out = dinov2_forward(t, image_tensor(img))
            write_npy(os.path.join(OUT, f"{name}_{h}x{w}.npy"), out.numpy())
        with torch.no_grad():
            out = dinov2_forward(t, image_tensor(random_image(75, 90, seed=75 * 90)), hidden_layer=1)
        write_npy(os.path.join(OUT, f"{name}_75x90_hidden1.npy"), out.numpy())
        print("wrote", name)


# ---------------------------------------------------------------- MobileNetV2 (torchvision)
HYPER = (6, 13, 17)


def mnv2_stages(model, x, upto):
    outs = []
    for i, f in enumerate(model.features):
        x = f(x)
        outs.append(x)
        if i == upto:
            break
    return outs


def hypercolumn(outs):
    ref = outs[HYPER[0]]
    h, w = ref.shape[-2:]
    parts = []
    for l in HYPER:
        a = outs[l]
        if a.shape[-2:] != (h, w):
            a = F.interpolate(a, size=(h, w), mode="bilinear", align_corners=False)
        a = a / a.norm(dim=1, keepdim=True).clamp_min(1e-30)
        parts.append(a)
    return torch.cat(parts, 1)[0].permute(1, 2, 0).reshape(h * w, -1)


def make_mobilenetv2(shared):
    torch.manual_seed(0)
    model = torchvision.models.mobilenet_v2(width_mult=0.35)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d):  # non-trivial statistics so folding is tested
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 1.5)
    model.eval()
    # The classifier is not part of the feature extractor (the loader ignores it): left out to keep the fixture small.
    sd = {k: v.numpy() for k, v in model.state_dict().items() if not k.endswith("num_batches_tracked") and not k.startswith("classifier")}
    write_safetensors(os.path.join(OUT, "mnv2_w035.safetensors"), sd)
    img = random_image(72, 88, seed=3)
    write_npy(os.path.join(OUT, "image_72x88.npy"), img)
    with torch.no_grad():
        outs = mnv2_stages(model, image_tensor(img), 18)
    write_npy(os.path.join(OUT, "mnv2_w035_hyper.npy"), hypercolumn(outs).numpy())
    for l in (3, 18):
        a = outs[l][0]
        write_npy(os.path.join(OUT, f"mnv2_w035_layer{l}.npy"), a.permute(1, 2, 0).reshape(-1, a.shape[0]).numpy())
    print("wrote mnv2_w035")

    # The real shared ImageNet weights on a real CamVid frame at 224x224, features[18].
    wpath = os.path.join(shared, "weights", "mobilenet_v2_imagenet.safetensors")
    ipath = os.path.join(shared, "data", "camvid", "CamVid", "val", "0016E5_07959.png")
    if not (os.path.exists(wpath) and os.path.exists(ipath)):
        print("shared data absent: real-weights fixture not written")
        return
    with open(wpath, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        data = f.read()
    meta = header.pop("__metadata__", {})
    real = torchvision.models.mobilenet_v2()
    state = {k: torch.from_numpy(np.frombuffer(data[v["data_offsets"][0]:v["data_offsets"][1]], dtype=np.float32)
                                 .reshape(v["shape"]).copy()) for k, v in header.items()}
    missing = real.load_state_dict(state, strict=False)
    assert not [k for k in missing.missing_keys if not k.endswith("num_batches_tracked")], missing
    real.eval()
    mean = torch.tensor([float(v) for v in meta["mean"].split(",")]).view(3, 1, 1)
    std = torch.tensor([float(v) for v in meta["std"].split(",")]).view(3, 1, 1)
    # The C++ test feeds the same 224x224 pixels: the frame's top-left 224x224 crop (no resampling).
    img = np.array(Image.open(ipath).convert("RGB"))[:224, :224]
    with torch.no_grad():
        x = image_tensor(img, mean, std)
        feats = real.features(x)
        logits = real.classifier(feats.mean((2, 3)))
    a = feats[0]
    write_npy(os.path.join(OUT, "mnv2_imagenet_camvid_layer18.npy"), a.permute(1, 2, 0).reshape(-1, a.shape[0]).numpy())
    print("wrote real-weights fixture; top-1 ImageNet class", int(logits.argmax()))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.path.join(HERE, "..", "..", "shared"))
    args = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    make_dinov2()
    make_mobilenetv2(args.shared)
