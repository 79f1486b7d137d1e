"""UAVDet-IR: a small anchor-free detector for small, dim targets in thermal frames.

- Input [B, 3, H, W] in [0, 1]: the grey frame and the two frames before it ([t, t-1, t-2]; a still
  image is [t, t, t]). The net looks at the frame and its absolute differences to the two earlier
  frames (frame dynamics, as the Anti-UAV 2025 track-1 winner does): small drones show by motion.
- Stem without strided convolutions: space-to-depth (lossless 4x4 -> 16 channels) then convs at
  stride 4, so no pixel is skipped before the first learnt filter.
- Backbone stages at strides 8, 16, 32, each entered by space-to-depth + 1x1 conv.
- Top-down FPN back to stride 4; one head at stride 4 (80x64 cells at 320x256):
  per-class centre heatmap (TTFNet/CenterNet-style, focal loss) and ltrb distances (GIoU loss).
- `Export` wraps it into the Ultralytics layout [1, 4+nc, N]: cx, cy, w, h in input pixels, then
  sigmoid class scores (with 3x3 peak suppression, so each object gives one strong cell).
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

STRIDE = 4  # output stride
MAX_STRIDE = 32  # input H and W must be multiples of this

# Named widths/depths (stages at strides 4/8/16/32, FPN head width). "v2" is the bundled model;
# "v3" doubles the parameters where the cells are few (stride 32: 80 cells at 320x256), which
# widens the context a box is judged in for ~15% more one-thread latency.
ARCHS = {
    "v2": dict(w=(16, 48, 80, 112), depth=(0, 1, 2, 1), head=24),
    "v3": dict(w=(16, 48, 80, 128), depth=(0, 1, 2, 3), head=24),
}


class ConvBN(nn.Sequential):
    def __init__(self, cin, cout, k=3, act=True):
        super().__init__(
            nn.Conv2d(cin, cout, k, 1, k // 2, bias=False),
            nn.BatchNorm2d(cout),
            nn.SiLU(inplace=True) if act else nn.Identity(),
        )


class Res(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.a = ConvBN(c, c, 3)
        self.b = ConvBN(c, c, 3, act=False)

    def forward(self, x):
        return F.silu(x + self.b(self.a(x)))


class SpaceToDepth(nn.Module):
    def __init__(self, r=2):
        super().__init__()
        self.r = r

    def forward(self, x):
        return F.pixel_unshuffle(x, self.r)


class Down(nn.Sequential):
    """Space-to-depth 2x then 1x1 conv, then `n` residual blocks."""

    def __init__(self, cin, cout, n):
        super().__init__(SpaceToDepth(2), ConvBN(4 * cin, cout, 1), *[Res(cout) for _ in range(n)])


class UAVDet(nn.Module):
    def __init__(self, nc=4, w=(16, 48, 80, 112), depth=(0, 1, 2, 1), head=24):
        super().__init__()
        self.nc = nc
        c4, c8, c16, c32 = w[0], w[1], w[2], w[3]
        self.stem = nn.Sequential(SpaceToDepth(4), ConvBN(16 * 3, c4, 3))
        self.s4 = nn.Sequential(*[Res(c4) for _ in range(depth[0])])
        self.s8 = Down(c4, c8, depth[1])
        self.s16 = Down(c8, c16, depth[2])
        self.s32 = Down(c16, c32, depth[3])
        # FPN (top-down), all to `head` channels at stride 4
        self.l32 = ConvBN(c32, c16, 1)
        self.f16 = ConvBN(c16, c16, 3)
        self.l16 = ConvBN(c16, c8, 1)
        self.f8 = ConvBN(c8, c8, 3)
        self.l8 = ConvBN(c8, c4, 1)
        self.f4 = ConvBN(c4, head, 3)
        self.head = ConvBN(head, head, 3)
        self.cls = nn.Conv2d(head, nc, 1)
        self.reg = nn.Conv2d(head, 4, 1)
        nn.init.constant_(self.cls.bias, -4.6)  # prior 0.01
        nn.init.constant_(self.reg.bias, 0.0)

    def forward(self, x):
        """x [B, 3, H, W] in [0, 1] ([t, t-1, t-2]) -> (heat logits [B, nc, H/4, W/4], ltrb px
        [B, 4, H/4, W/4])."""
        cur = x[:, 0:1]
        # differences are a few grey levels: x4 brings them near the frame's own range
        x = torch.cat([cur - 0.5, (cur - x[:, 1:2]).abs() * 4.0, (cur - x[:, 2:3]).abs() * 4.0], 1)
        p4 = self.s4(self.stem(x))
        p8 = self.s8(p4)
        p16 = self.s16(p8)
        p32 = self.s32(p16)
        t = self.f16(p16 + F.interpolate(self.l32(p32), scale_factor=2.0, mode="nearest"))
        t = self.f8(p8 + F.interpolate(self.l16(t), scale_factor=2.0, mode="nearest"))
        t = self.f4(p4 + F.interpolate(self.l8(t), scale_factor=2.0, mode="nearest"))
        t = self.head(t)
        heat = self.cls(t)
        # distances from the cell centre to the box sides, in input pixels (softplus keeps > 0)
        ltrb = F.softplus(self.reg(t)) * (2.0 * STRIDE)
        return heat, ltrb


def _strided_conv(s2d: SpaceToDepth, conv: nn.Conv2d) -> nn.Conv2d:
    """The convolution on the input that equals `conv` applied after `s2d`: a k x k conv over
    r x r cells is a (k r) x (k r) conv with stride r, padding p r (same MACs). Weight channel
    c r r + i r + j (pixel (i, j) of cell channel c) moves to kernel position (ky r + i, kx r + j)."""
    r, k, p = s2d.r, conv.kernel_size[0], conv.padding[0]
    o, cin = conv.out_channels, conv.in_channels // (r * r)
    w = conv.weight.detach().reshape(o, cin, r, r, k, k).permute(0, 1, 4, 2, 5, 3).reshape(o, cin, k * r, k * r)
    out = nn.Conv2d(cin, o, k * r, stride=r, padding=p * r, bias=conv.bias is not None)
    out.weight.data.copy_(w)
    if conv.bias is not None:
        out.bias.data.copy_(conv.bias.detach())
    return out


def fuse_space_to_depth(net: UAVDet) -> UAVDet:
    """A copy of `net` for inference with every space-to-depth + conv pair replaced by the equal
    strided convolution: the same function, but ONNX Runtime runs it without the 6-D transposes
    that pixel_unshuffle exports to (18% of the one-thread time at 320x256)."""
    import copy

    net = copy.deepcopy(net).eval()
    for seq in (net.stem, net.s8, net.s16, net.s32):
        s2d, convbn = seq[0], seq[1]
        assert isinstance(s2d, SpaceToDepth) and isinstance(convbn, ConvBN)
        convbn[0] = _strided_conv(s2d, convbn[0])
        seq[0] = nn.Identity()
    return net


def grid_centres(h, w, device=None, dtype=torch.float32):
    ys = (torch.arange(h, device=device, dtype=dtype) + 0.5) * STRIDE
    xs = (torch.arange(w, device=device, dtype=dtype) + 0.5) * STRIDE
    return ys.view(1, h, 1).expand(1, h, w), xs.view(1, 1, w).expand(1, h, w)


class Export(nn.Module):
    """Ultralytics-layout output [B, 4+nc, N]: cx, cy, w, h (input px), sigmoid scores.

    `box_bias` (bw, bh) px is added to every box's width and height about its centre: the size
    offset between the net's boxes and the labels' convention, fitted on train detections
    (fit_box_bias.py), so reported boxes are as tight as the labels are."""

    def __init__(self, net: UAVDet, peak=True, box_bias=(0.0, 0.0)):
        super().__init__()
        self.net = net
        self.peak = peak
        self.box_bias = (float(box_bias[0]), float(box_bias[1]))

    def forward(self, images):
        heat, ltrb = self.net(images)
        b, nc, h, w = heat.shape
        s = torch.sigmoid(heat)
        if self.peak:  # keep local maxima only (3x3), as CenterNet does, so NMS has little to do
            s = s * (F.max_pool2d(s, 3, 1, 1) == s).to(s.dtype)
        # cell centres from the feature map's own shape (dynamic H, W)
        ones = torch.ones_like(heat[:, :1])
        ys = (torch.cumsum(ones, 2) - 0.5) * STRIDE
        xs = (torch.cumsum(ones, 3) - 0.5) * STRIDE
        l, t, r, bt = ltrb[:, 0:1], ltrb[:, 1:2], ltrb[:, 2:3], ltrb[:, 3:4]
        cx = xs + (r - l) * 0.5
        cy = ys + (bt - t) * 0.5
        w = (l + r + self.box_bias[0]).clamp(min=1.0)
        h = (t + bt + self.box_bias[1]).clamp(min=1.0)
        out = torch.cat([cx, cy, w, h, s], 1)
        return out.flatten(2)


def build(arch: str, nc: int) -> "UAVDet":
    return UAVDet(nc, **ARCHS[arch])


def load(path, nc: int) -> "UAVDet":
    """The net of a training checkpoint or snapshot (EMA weights where there are both), in eval
    mode; checkpoints written before `arch` had a name are "v2"."""
    ck = torch.load(path, map_location="cpu", weights_only=False)
    net = build(ck.get("arch", {}).get("name", "v2"), nc)
    net.load_state_dict(ck["ema"] if "ema" in ck else ck["model"])
    return net.eval()


def n_params(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())
