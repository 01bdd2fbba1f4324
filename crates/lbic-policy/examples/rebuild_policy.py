# Usage: python3 rebuild_policy.py POLICY_DIR REF.csv RUST_FF.csv  (RUST_FF.csv from the policy_feedforward example)
# Pure-Python rebuild of the lbic policy from policy.json + policy.safetensors (no numpy/torch):
# the same computation a PyTorch nn.Sequential would do; compares a few samples with Rust.
import json, struct, csv, sys, math
pdir, ref, rust = sys.argv[1], sys.argv[2], sys.argv[3]
meta = json.load(open(pdir + "/policy.json"))
raw = open(pdir + "/" + meta["weights_file"], "rb").read()
n = struct.unpack("<Q", raw[:8])[0]
hdr = json.loads(raw[8:8 + n]); data = raw[8 + n:]
T = {}
for name, info in hdr.items():
    if name == "__metadata__": continue
    assert info["dtype"] == "F32" and info["shape"] == meta["tensors"][name], name
    a, b = info["data_offsets"]
    T[name] = (info["shape"], struct.unpack("<%df" % ((b - a) // 4), data[a:b]))
net, norm = meta["net"], meta["normalisation"]
h, F = net["half_window"], net["kernel_height"]
rows = list(csv.DictReader(open(ref)))
y = [[float(r["ydes_q%d_rad" % d]) for d in range(3)] for r in rows]
q = len(y)
p = [[y[k][d] / norm["pos_scale_rad"][d] for d in range(3)] for k in range(q)]
v = [[(p[k][d] - p[max(k - 1, 0)][d]) / norm["dt_s"] for d in range(3)] for k in range(q)]
a = [[(v[k][d] - v[max(k - 1, 0)][d]) / norm["dt_s"] for d in range(3)] for k in range(q)]
chan = [p, v, a]
kw, pad = [3, 3, 2, 2, 1, 1], [1, 1, 0, 0, 0, 0]
def forward(dof, k):
    x = [[[chan[c][k - h + t][d] if 0 <= k - h + t < q else 0.0 for d in range(3)] for t in range(2 * h + 1)] for c in range(3)]
    for j in range(6):
        (co, ci, kh, kwj), W = T["pi%d.conv%d.weight" % (dof, j + 1)]
        _, B = T["pi%d.conv%d.bias" % (dof, j + 1)]
        H, Wd = len(x[0]), len(x[0][0])
        H2, W2 = H - kh + 1, Wd + 2 * pad[j] - kwj + 1
        y2 = []
        for o in range(co):
            plane = []
            for t in range(H2):
                row = []
                for u in range(W2):
                    s = B[o]
                    for i in range(ci):
                        for r in range(kh):
                            for s2 in range(kwj):
                                col = u + s2 - pad[j]
                                if 0 <= col < Wd:
                                    s += W[((o * ci + i) * kh + r) * kwj + s2] * x[i][t + r][col]
                    row.append(max(s, 0.0))
                plane.append(row)
            y2.append(plane)
        x = y2
    z = [x[c][t][0] for c in range(len(x)) for t in range(len(x[0]))]  # flatten channel-major
    nfc = len(net["fc_hidden"]) + 1
    for j in range(nfc):
        (o, i), W = T["pi%d.fc%d.weight" % (dof, j + 1)]
        _, B = T["pi%d.fc%d.bias" % (dof, j + 1)]
        z = [B[r] + sum(W[r * i + c] * z[c] for c in range(i)) for r in range(o)]
        if j + 1 < nfc: z = [max(t, 0.0) for t in z]
    return z[0] * norm["u_scale"][dof]
rust_u = [list(map(float, l.split(",")[1:])) for l in open(rust) if l.strip()]
worst = 0.0
for k in [0, 5, q // 3, q // 2, q - 1]:
    for d in range(3):
        e = abs(forward(d, k) - rust_u[k][d]); worst = max(worst, e)
        print("k=%d DoF%d python %.4f rust %.4f" % (k, d, forward(d, k), rust_u[k][d]))
print("max |python - rust| = %.2e pressure units" % worst)
