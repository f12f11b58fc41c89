"""Does a uniqueness cue (SGBM's test in correlation form) help the confidence rank errors? (issue 17)

For every devval pair: the default inference with the left-right check and the confidence cues
(``WithConfidence(with_passes(net, 3), lr_check=True)``, what ``frsnet evaluate --confidence
--lr-check`` runs), the ZNCC at the estimate and the best ZNCC of any other integer disparity
(``confidence.rival_zncc``, the estimate's own peak ±1.5 px left out); the margin ``m`` between
them enters the geometric mean as one more term, ``exp(−max(s − m, 0) / s)`` with ``s`` = 0.05
(the local search's margin) or 0.1. Per family: AUC, bad-3 of the 50 % most confident pixels and
bad-3 at SGBM's mask density (read off the mean curve, as docs/confidence.md), against SGBM's
(``scripts/results/confidence/sgbm_s16_summary.json``). Validation only, two fixed forms.

    OMP_NUM_THREADS=1 python scripts/uniqueness_probe.py > uniqueness_probe.txt
"""
import json, time, numpy as np, torch
from frsnet.api import load_model, with_passes
from frsnet.data.index import IndexDataset
from frsnet.models.confidence import WithConfidence, zncc, rival_zncc
from frsnet.eval.sparsification import curve_at, pair_fields, summarize
torch.set_num_threads(1)
net = WithConfidence(with_passes(load_model('frsnet_aa_fast', 'default'), 3), lr_check=True)
ds = IndexDataset('../shared/devval')
sg = json.load(open('scripts/results/confidence/sgbm_s16_summary.json'))['confidence_sparsification']
rows = {}
cache = {}
for i in range(len(ds)):
    t0 = time.perf_counter()
    it = ds[i]
    l, r = it['left'][None], it['right'][None]
    with torch.inference_mode():
        d, conf, terms = net(l, r, cues=True)
        zd = zncc(l, r, d)
        riv = rival_zncc(l, r, d)
    m = zd - riv
    gt, valid = it['disp'][0].numpy(), it['valid'][0].numpy()
    logs = {k: torch.log(v.clamp(min=1e-12)) for k, v in terms.items()}
    base_mask = torch.stack(list(terms.values())).amin(0) > 0
    variants = {}
    variants['base'] = conf
    for name, u in {'u05': torch.exp(-(0.05 - m).clamp(min=0) / 0.05),
                    'u10': torch.exp(-(0.1 - m).clamp(min=0) / 0.1)}.items():
        lg = (sum(logs.values()) + torch.log(u.clamp(min=1e-12))) / (len(logs) + 1)
        variants[name] = torch.where(base_mask, torch.exp(lg), torch.zeros_like(lg))
    g = it['group']
    for k, c in variants.items():
        f = pair_fields(d[0, 0].numpy(), gt, valid, c[0, 0].numpy())
        rows.setdefault(k, []).append({**f, 'group': g})
        print(i, g, round(time.perf_counter() - t0, 1), {k: round(rows[k][-1]['conf_auc'], 2) for k in rows}, flush=True)
for k, rs in rows.items():
    print('==', k)
    for g, m in summarize(rs).items():
        dens = sg[g]['conf_density']
        print(f"  {g:28s} auc {m['conf_auc']:.3f} at50 {m['conf_bad3_at_50']:.3f} at SGBM density {dens:.3f}: "
              f"{curve_at(m['conf_curve'], dens):.3f} (SGBM {sg[g]['conf_bad3_kept']:.3f})")
