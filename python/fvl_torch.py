"""fvl's learned box models in PyTorch: load an fvl checkpoint into an equivalent torch.nn.Module.

No build step: this file needs only PyTorch (Debian's python3-torch, or any torch >= 1.13). fvl
checkpoints (format 2: `fvl train`'s best.pt / last.pt, models/kitti/*.pt) are PyTorch archives
whose tensors carry the C++ model's names, so they load into the modules below with
load_state_dict(strict=True); the equations are those of src/fvl/models/rnn_ed.hpp (RNN-ED-X,
-XE, -XO, -XOE, Yao et al., ICRA 2019), rnn_ed_cvae.hpp (CVAE-X .. -XOE: RNN-ED drawing many
futures, model.sample(...)) and conv1d.hpp (Conv1D, Yagi et al.), and the fixed input
normalisation that of src/fvl/models/inputs.hpp, all in float32. fvl's test_python_torch checks
that they give the C++ model's outputs within 1e-5 on the shipped models.

    import torch, fvl_torch
    model = fvl_torch.load("models/kitti/rnn-ed-xoe.pt")       # eval mode
    boxes = model(past_boxes, image_size, past_flow=o, planned_ego=e)   # [B, delta, 4] pixels

Inputs, for B windows of tau observed frames t0-tau+1 .. t0 (tau = model.past, delta =
model.future), all float32:
    past_boxes   [B, tau, 4]   the boxes X (cx, cy, w, h) in pixels
    image_size   [B, 2]        (width, height) in pixels
    past_flow    [B, tau, 50]  O_t: the 5 x 5 ROI-pooled flow (u, v interleaved per cell, pixels per
                               frame; the motion from frame t-1 to t), for -XO, -XOE and Conv1D
    planned_ego  [B, delta, 3] E_{t0+1..t0+delta}: the car's pose (yaw rad, x forward m, z right m)
                               at t0+i in its frame at t0, for -XE and -XOE
    past_ego     [B, tau, 3]   the car's poses at t0-tau+1 .. t0 in its frame at t0, for Conv1D
The output is the predicted boxes Y_{t0+1..t0+delta} in pixels; model.offsets(...) gives the
network's own output, (Y - X_{t0}) / (W, H, W, H).

Run as a program it prints what a checkpoint holds: python3 fvl_torch.py CHECKPOINT.
"""

import json
import sys

import torch
from torch import nn

__all__ = ["RnnEd", "RnnEdCvae", "Conv1D", "load", "read_checkpoint", "build_model"]

FLOW_DIM = 5 * 5 * 2  # the 5 x 5 ROI grid, (u, v) per cell (data/track.hpp)
FLOW_SCALE = 100.0  # normalised image units per frame -> percent (inputs.hpp)
EGO_METRES = 10.0  # metres of ego translation per unit (inputs.hpp)
VELOCITY_SCALE = 100.0  # the box velocity input: normalised image units per frame -> percent (inputs.hpp)
CHECKPOINT_FORMAT, CHECKPOINT_VERSION = "fvl-checkpoint", 2


def box_scale(image_size):
    """(W, H, W, H) per window, [B, 1, 4]."""
    return image_size.float().repeat(1, 2).unsqueeze(1)


def normalise_boxes(boxes, image_size):
    return boxes / box_scale(image_size)


def box_features(x, velocity):
    """RNN-ED's box input from normalised boxes x [B, T, 4]: x, or with `velocity` (config
    "box_input": "position+velocity") [x, VELOCITY_SCALE * (x_t - x_{t-1})], 0 at the first frame."""
    if not velocity:
        return x
    d = torch.zeros_like(x)
    d[:, 1:] = (x[:, 1:] - x[:, :-1]) * VELOCITY_SCALE
    return torch.cat([x, d], 2)


def normalise_flow(flow, image_size):
    per_unit = image_size.float().repeat(1, flow.shape[-1] // 2).unsqueeze(1)
    return flow * (FLOW_SCALE / per_unit)


def normalise_ego(ego):
    return ego * torch.tensor([1.0, 1.0 / EGO_METRES, 1.0 / EGO_METRES], dtype=ego.dtype)


class _BoxModel(nn.Module):
    """What both model families share: the horizon and offsets -> boxes."""

    def __init__(self, config):
        super().__init__()
        self.config = dict(config)
        self.past, self.future, self.hidden = int(config["past"]), int(config["future"]), int(config["hidden"])

    def forward(self, past_boxes, image_size, past_flow=None, planned_ego=None, past_ego=None):
        """The predicted boxes [B, delta, 4] in pixels."""
        offsets = self.offsets(past_boxes, image_size, past_flow, planned_ego, past_ego)
        return offsets * box_scale(image_size) + past_boxes[:, -1:, :]

    def _check(self, name, t, frames, width):
        if t is None:
            raise ValueError(f"{self.display_name()} needs {name} [B, {frames}, {width}]")
        if t.dim() != 3 or t.shape[1] != frames or t.shape[2] != width:
            raise ValueError(f"{self.display_name()}: {name} has shape {list(t.shape)}, expected [B, {frames}, {width}]")


class RnnEd(_BoxModel):
    """The paper's multi-stream GRU encoder-decoder (src/fvl/models/rnn_ed.hpp):

    encoders  h^X_t = GRU_X(phi_X(X_t), h^X_{t-1}),  h^O_t = GRU_O(phi_O(O_t), h^O_{t-1}), h_0 = 0
    fusion    H = phi_H(Average(h^X_t0, h^O_t0))
    decoder   h_{t0+i} = GRU_Y(Average(phi_Y(h_{t0+i-1}), phi_e(E_{t0+i})), h_{t0+i-1}), h_t0 = H
    output    (Y_{t0+i} - X_t0) / (W, H, W, H) = phi_out(h_{t0+i})
    Every phi is linear + ReLU but phi_out (linear); the streams a variant lacks are not built.
    With config "arch": "keras" (the authors' Keras code): ReLU GRU candidates, a zero first
    decoder input in place of phi_Y(H), and tanh(phi_out(h)). With "box_input":
    "position+velocity", phi_X reads the box and its change since the frame before (box_features).
    """

    def __init__(self, config):
        super().__init__(config)
        variant = config["variant"]
        if variant not in ("x", "xe", "xo", "xoe"):
            raise ValueError(f"unknown RNN-ED variant {variant!r}")
        self.variant = variant
        arch = config.get("arch", "fvl")
        if arch not in ("fvl", "keras"):
            raise ValueError(f"unknown RNN-ED architecture {arch!r}")
        self.keras = arch == "keras"
        box_input = config.get("box_input", "position")
        if box_input not in ("position", "position+velocity"):
            raise ValueError(f"unknown box input {box_input!r}")
        self.velocity = box_input == "position+velocity"
        self.uses_flow, self.uses_ego = "o" in variant, "e" in variant
        h = self.hidden
        # Registered in the C++ model's order (rnn_ed.cpp), so the state dicts list alike.
        self.phi_X = nn.Linear(8 if self.velocity else 4, h)
        self.gru_X = nn.GRUCell(h, h)
        if self.uses_flow:
            self.phi_O = nn.Linear(FLOW_DIM, h)
            self.gru_O = nn.GRUCell(h, h)
        self.phi_H = nn.Linear(h, h)
        self.phi_Y = nn.Linear(h, h)
        if self.uses_ego:
            self.phi_e = nn.Linear(3, h)
        self.gru_Y = nn.GRUCell(h, h)
        self.phi_out = nn.Linear(h, 4)

    def display_name(self):
        return "RNN-ED-" + self.variant.upper()

    def _gru(self, cell, x, h):
        if not self.keras:
            return cell(x, h)
        # GRUCell's gates with a ReLU candidate (nn.GRUCell has only tanh).
        gi = nn.functional.linear(x, cell.weight_ih, cell.bias_ih).chunk(3, 1)
        gh = nn.functional.linear(h, cell.weight_hh, cell.bias_hh).chunk(3, 1)
        r, z = torch.sigmoid(gi[0] + gh[0]), torch.sigmoid(gi[1] + gh[1])
        n = torch.relu(gi[2] + r * gh[2])
        return (1 - z) * n + z * h

    def encode(self, x, o=None):
        """H from the normalised past boxes x [N, T, 4] (box_features: [N, T, 8] with the velocity
        input) and flow o [N, T, 50]."""
        h_x = x.new_zeros(x.shape[0], self.hidden)
        for t in range(x.shape[1]):
            h_x = self._gru(self.gru_X, torch.relu(self.phi_X(x[:, t])), h_x)
        if not self.uses_flow:
            return torch.relu(self.phi_H(h_x))
        h_o = o.new_zeros(o.shape[0], self.hidden)
        for t in range(o.shape[1]):
            h_o = self._gru(self.gru_O, torch.relu(self.phi_O(o[:, t])), h_o)
        return torch.relu(self.phi_H((h_x + h_o) * 0.5))

    def decode(self, H, e=None):
        """Normalised offsets [N, delta, 4] from H [N, hidden] (and normalised E e [N, delta, 3])."""
        h, out = H, []
        for i in range(self.future):
            f = torch.zeros_like(h) if self.keras and i == 0 else torch.relu(self.phi_Y(h))
            if self.uses_ego:
                f = (f + torch.relu(self.phi_e(e[:, i]))) * 0.5
            h = self._gru(self.gru_Y, f, h)
            y = self.phi_out(h)
            out.append(torch.tanh(y) if self.keras else y)
        return torch.stack(out, 1)

    def inputs(self, past_boxes, image_size, past_flow=None, planned_ego=None):
        """The normalised inputs (x, o, e) of the variant's streams (None for those it lacks)."""
        self._check("past_boxes", past_boxes, self.past, 4)
        x = box_features(normalise_boxes(past_boxes, image_size), self.velocity)
        o = e = None
        if self.uses_flow:
            self._check("past_flow", past_flow, self.past, FLOW_DIM)
            o = normalise_flow(past_flow, image_size)
        if self.uses_ego:
            self._check("planned_ego", planned_ego, self.future, 3)
            e = normalise_ego(planned_ego)
        return x, o, e

    def offsets(self, past_boxes, image_size, past_flow=None, planned_ego=None, past_ego=None):
        x, o, e = self.inputs(past_boxes, image_size, past_flow, planned_ego)
        return self.decode(self.encode(x, o), e)


def _gaussian_head(cin, hidden, latent):
    # Linear, ReLU, Linear to a Gaussian's mean and log variance (rnn_ed_cvae.cpp's gaussian_head).
    return nn.Sequential(nn.Linear(cin, hidden), nn.ReLU(), nn.Linear(hidden, 2 * latent))


class RnnEdCvae(_BoxModel):
    """CVAE-X, -XE, -XO, -XOE (src/fvl/models/rnn_ed_cvae.hpp): RNN-ED with a conditional-VAE
    latent z between its encoders and its decoder, so that it draws many futures per window:

    prior     [mu_p, log sigma_p^2] = MLP_p(H),  H RNN-ED's fused encoder state
    decoder   RNN-ED's decoder from H_z = ReLU(phi_z([H, z])) in place of H

    forward() and offsets() decode at z = mu_p, the model's single best guess; sample() draws k
    futures z = mu_p + sigma_p eps, eps ~ N(0, I) from a torch.Generator (the same seed as fvl's
    --sample-seed gives fvl's own draws), spread about the best guess by the checkpoint's "spread"
    (offsets best + spread * (offsets - best); fvl train sets it). The recognition net (phi_F,
    future_encoder, posterior) serves training only: it is loaded, not run.
    """

    LOG_VAR_MIN, LOG_VAR_MAX = -12.0, 8.0  # rnn_ed_cvae.cpp's bounds on log sigma^2

    def __init__(self, config):
        super().__init__(config)
        h, z = self.hidden, int(config["latent"])
        self.latent = z
        self.spread = float(config.get("spread", 1.0))  # fvl train --spread: the futures about the best guess
        self.rnn_ed = RnnEd(config)
        self.prior = _gaussian_head(h, h, z)
        self.phi_F = nn.Linear(4, h)
        self.future_encoder = nn.GRU(h, h, batch_first=True, bidirectional=True)
        self.posterior = _gaussian_head(3 * h, h, z)
        self.phi_z = nn.Linear(h + z, h)

    def display_name(self):
        return "CVAE-" + self.rnn_ed.variant.upper()

    def _prior(self, H):
        mean, log_var = self.prior(H).chunk(2, -1)
        return mean, log_var.clamp(self.LOG_VAR_MIN, self.LOG_VAR_MAX)

    def _decode(self, H, z, e):
        """Normalised offsets [M, N, delta, 4] for each z of [M, N, latent]."""
        m, n = z.shape[0], H.shape[0]
        hz = torch.relu(self.phi_z(torch.cat([H.unsqueeze(0).expand(m, n, H.shape[1]), z], 2))).reshape(m * n, -1)
        ez = None if e is None else e.unsqueeze(0).expand(m, *e.shape).reshape(m * n, *e.shape[1:])
        return self.rnn_ed.decode(hz, ez).view(m, n, self.future, 4)

    def offsets(self, past_boxes, image_size, past_flow=None, planned_ego=None, past_ego=None):
        x, o, e = self.rnn_ed.inputs(past_boxes, image_size, past_flow, planned_ego)
        H = self.rnn_ed.encode(x, o)
        return self._decode(H, self._prior(H)[0].unsqueeze(0), e).squeeze(0)

    def sample(self, past_boxes, image_size, k, generator=None, past_flow=None, planned_ego=None, past_ego=None):
        """k futures [k, B, delta, 4] in pixels."""
        x, o, e = self.rnn_ed.inputs(past_boxes, image_size, past_flow, planned_ego)
        H = self.rnn_ed.encode(x, o)
        mean, log_var = self._prior(H)
        eps = torch.randn(k, H.shape[0], self.latent, generator=generator, dtype=H.dtype)
        offsets = self._decode(H, mean.unsqueeze(0) + (0.5 * log_var).exp().unsqueeze(0) * eps, e)
        if self.spread != 1.0:
            best = self._decode(H, mean.unsqueeze(0), e)
            offsets = best + self.spread * (offsets - best)
        return offsets * box_scale(image_size).unsqueeze(0) + past_boxes[:, -1:, :].unsqueeze(0)


def _conv(layers, cin, cout, kernel, transposed=False):
    # Yagi et al.'s Conv_BN: convolution, batch norm, ReLU (conv1d.cpp's add_conv / add_deconv).
    layers += [(nn.ConvTranspose1d if transposed else nn.Conv1d)(cin, cout, kernel), nn.BatchNorm1d(cout), nn.ReLU()]


def _stream(cin, c):
    layers = []
    for a, b in ((cin, c // 4), (c // 4, c // 2), (c // 2, c), (c, c)):
        _conv(layers, a, b, 3)
    return nn.Sequential(*layers)


class Conv1D(_BoxModel):
    """Yagi et al.'s convolution-deconvolution baseline as fvl builds it (src/fvl/models/conv1d.hpp):
    three streams (boxes, flow, past ego-motion) of four kernel-3 convolutions, a 1x1 block, four
    transposed convolutions and a 1x1 output, batch norm and ReLU after all but the output. Call
    eval() before predicting (load() does): batch norm then uses its running statistics."""

    def __init__(self, config):
        super().__init__(config)
        c, tau, delta = self.hidden, self.past, self.future
        if c < 4 or c % 4 or tau < 9 or delta < 1:
            raise ValueError(f"Conv1D needs a width that is a multiple of 4 and at least 9 past frames, got {config}")
        self.enc_X, self.enc_O, self.enc_ego = _stream(4, c), _stream(FLOW_DIM, c), _stream(3, c)
        inter = []
        _conv(inter, 3 * c, 2 * c, 1)
        _conv(inter, 2 * c, 2 * c, 1)
        self.inter = nn.Sequential(*inter)
        dec = []
        for a, b, k in ((2 * c, c, 3 + max(0, delta - tau)), (c, c // 2, 3), (c // 2, c // 4, 3), (c // 4, c // 4, 3)):
            _conv(dec, a, b, k, transposed=True)
        self.dec = nn.Sequential(*dec)
        self.out = nn.Conv1d(c // 4, 4, 1)

    def display_name(self):
        return "Conv1D"

    def offsets(self, past_boxes, image_size, past_flow=None, planned_ego=None, past_ego=None):
        self._check("past_boxes", past_boxes, self.past, 4)
        self._check("past_flow", past_flow, self.past, FLOW_DIM)
        self._check("past_ego", past_ego, self.past, 3)
        # [B, T, C] -> [B, C, T]: channels over time.
        x = normalise_boxes(past_boxes, image_size).transpose(1, 2)
        o = normalise_flow(past_flow, image_size).transpose(1, 2)
        e = normalise_ego(past_ego).transpose(1, 2)
        z = torch.cat([self.enc_X(x), self.enc_O(o), self.enc_ego(e)], 1)
        y = self.out(self.dec(self.inter(z)))  # [B, 4, max(tau, delta)]
        return y[:, :, : self.future].transpose(1, 2)


def build_model(config):
    """An untrained model for a checkpoint's "model" configuration."""
    kind = config.get("kind")
    if kind == "rnn_ed":
        return RnnEd(config)
    if kind == "rnn_ed_cvae":
        return RnnEdCvae(config)
    if kind == "conv1d":
        return Conv1D(config)
    if kind == "ego":
        raise ValueError("an fvl future ego-motion predictor (fvl train --model ego), not a box model: "
                         "fvl_torch loads RNN-ED, CVAE and Conv1D checkpoints")
    raise ValueError(f"unknown fvl model kind {kind!r} (expected rnn_ed, rnn_ed_cvae or conv1d)")


def read_checkpoint(path):
    """(header, state_dict) of an fvl checkpoint: the header is the archive's extra/fvl.json."""
    extra = {"fvl.json": ""}
    try:
        archive = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except RuntimeError as e:
        raise ValueError(f"{path}: not an fvl checkpoint of format {CHECKPOINT_VERSION} (a PyTorch archive); "
                         f"an older one is rewritten by `fvl checkpoint {path} --convert NEW.pt` ({e})") from None
    if not extra["fvl.json"]:
        raise ValueError(f"{path}: a PyTorch archive without fvl's header (extra/fvl.json): not an fvl checkpoint")
    header = json.loads(extra["fvl.json"])
    if header.get("format") != CHECKPOINT_FORMAT or header.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"{path}: format {header.get('format')!r} version {header.get('version')!r}, "
                         f"expected {CHECKPOINT_FORMAT!r} version {CHECKPOINT_VERSION}")
    return header, archive.state_dict()


def load(path):
    """The model of an fvl checkpoint file, in eval mode; its header is model.header."""
    header, state = read_checkpoint(path)
    if "model" not in header:
        raise ValueError(f"{path}: the header has no model configuration")
    model = build_model(header["model"])
    model.load_state_dict(state, strict=True)
    model.header = header
    return model.eval()


def _main(argv):
    if len(argv) != 2:
        print("usage: fvl_torch.py CHECKPOINT", file=sys.stderr)
        return 2
    try:
        model = load(argv[1])
    except (ValueError, OSError) as e:
        print(f"fvl_torch: error: {e}", file=sys.stderr)
        return 2
    n = sum(p.numel() for p in model.parameters())
    print(f"{argv[1]}: {model.display_name()} hidden {model.hidden}, {model.past} past and {model.future} future frames, "
          f"{n:,} parameters; written by fvl {model.header.get('fvl_version', 'before 0.5')}")
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv))
