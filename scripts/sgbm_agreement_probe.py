"""Does a second opinion from OpenCV SGBM help the confidence rank errors? (issue 17)

For every devval pair: the default inference with the left-right check and the confidence cues
(``WithConfidence(with_passes(net, 3), lr_check=True)``, what ``frsnet evaluate --confidence
--lr-check`` runs), then SGBM 3-way (project defaults, holes not filled) searching a range taken from
the network's own estimate (``eval.sgbm.range_for``: its largest disparity × 1.1; no ground truth). Two kinds of
form: the agreement ``|d − d_sgbm|`` as one more geometric-mean term, ``exp(−|d − d_sgbm| / 1 px)`` where
SGBM accepted the pixel and a fixed floor (0.05, 0.3, 1) where it rejected it (uniqueness, left-right,
speckle); or SGBM's verdict first (``confidence.opinion_tier``: agrees within 1, 2 or 3 px / rejected /
contradicts, each a third of [0, 1]), the cues within (what ``--sgbm-check`` does, with 3 px). Per family: AUC, bad-3
of the 50 % most confident pixels and bad-3 at SGBM's mask density (read off the mean curve, as
docs/confidence.md), against SGBM's own (``scripts/results/confidence/sgbm_s16_summary.json``: SGBM at
the ground truth's range, the yardstick of docs/confidence.md). Validation only; the forms are fixed
below, global, nothing per image.

    OMP_NUM_THREADS=1 python scripts/sgbm_agreement_probe.py [--cache runs/sgbm_agree] > out.txt

The network's outputs are cached per pair (``--cache``) so that a second run only re-scores.
"""
import argparse, json, os, time, numpy as np, torch
from frsnet.api import load_model, with_passes
from frsnet.data.index import IndexDataset
from frsnet.eval.sgbm import SGBMMatcher, range_for
from frsnet.models.confidence import WithConfidence
from frsnet.eval.sparsification import curve_at, pair_fields, summarize

ap = argparse.ArgumentParser()
ap.add_argument('--cache', default='runs/sgbm_agree')
ap.add_argument('--weights', default='default')
args = ap.parse_args()
torch.set_num_threads(1)
os.makedirs(args.cache, exist_ok=True)
net = None
ds = IndexDataset('../shared/devval')
sg = json.load(open('scripts/results/confidence/sgbm_s16_summary.json'))['confidence_sparsification']


rows = {}
for i in range(len(ds)):
    t0 = time.perf_counter()
    it = ds[i]
    path = os.path.join(args.cache, f'{i:03d}.npz')
    if os.path.exists(path):
        z = np.load(path)
        d, terms = z['d'], {k[2:]: z[k] for k in z.files if k.startswith('t_')}
    else:
        if net is None:
            net = WithConfidence(with_passes(load_model('frsnet_aa_fast', args.weights), 3), lr_check=True)
        l, r = it['left'][None], it['right'][None]
        with torch.inference_mode():
            dt, conf, tt = net(l, r, cues=True)
        d = dt[0, 0].numpy()
        terms = {k: v[0, 0].numpy() for k, v in tt.items()}
        np.savez_compressed(path, d=d, **{'t_' + k: v for k, v in terms.items()})
    m = SGBMMatcher(max_disparity=range_for(float(d.max()), d.shape[1]), fill=False)
    s, invalid = m.compute(it['left'], it['right'])
    gt, valid = it['disp'][0].numpy(), it['valid'][0].numpy()
    logs = [np.log(np.clip(v, 1e-12, None)) for v in terms.values()]
    base_ok = np.min(np.stack(list(terms.values())), 0) > 0
    diff = np.abs(d - s)
    base = np.where(base_ok, np.exp(sum(logs) / len(logs)), 0.0)
    variants = {'base': base}
    for name, floor in {'agree_f05': 0.05, 'agree_f30': 0.3, 'agree_f100': 1.0}.items():  # one more term
        a = np.where(invalid, floor, np.exp(-diff / 1.0))
        lg = (sum(logs) + np.log(np.clip(a, 1e-12, None))) / (len(logs) + 1)
        variants[name] = np.where(base_ok, np.exp(lg), 0.0)
    for t in (1, 2, 3):  # the verdict first (agrees within t px / rejected / contradicts), the cues within
        tier = np.where(invalid, 0.5, (diff <= t).astype(np.float64))
        variants[f'verdict_{t}px'] = np.where(base_ok, (2 * tier + base) / 3, 0.0)
    g = it['group']
    for k, c in variants.items():
        f = pair_fields(d, gt, valid, c.astype(np.float32))
        rows.setdefault(k, []).append({**f, 'group': g})
    print(i, g, round(time.perf_counter() - t0, 1), {k: round(rows[k][-1]['conf_auc'], 2) for k in rows},
          flush=True)
for k, rs in rows.items():
    print('==', k)
    for g, m in summarize(rs).items():
        dens = sg[g]['conf_density']
        print(f"  {g:28s} auc {m['conf_auc']:.3f} at50 {m['conf_bad3_at_50']:.3f} at SGBM density {dens:.3f}: "
              f"{curve_at(m['conf_curve'], dens):.3f} (SGBM {sg[g]['conf_bad3_kept']:.3f})")
