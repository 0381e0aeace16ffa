import torch; torch.set_num_threads(1)
from torchnav.office import office
from torchnav.env import vision_offsets
tr = office(20, 0); ho = office(20, 1)
offs = vision_offsets(5, "paper")
def view(d):
    H, W = d.occupied.shape
    r0, c0 = d.start
    v = []
    for dr, dc in offs.tolist():
        r, c = r0+dr, c0+dc
        v.append(1 if not (0<=r<H and 0<=c<W) or d.occupied[r,c] else -1)
    return tuple(v)
for name, ds in (("train", tr), ("held", ho)):
    print(name, [ (d.start, d.goal) for d in ds][:5])
fps = {}
for d in tr + ho:
    k = (d.start, d.start_heading, d.goal, view(d))
    fps.setdefault(k, []).append(d.name)
print("distinct", len(fps), "of", len(tr+ho))
for k, v in fps.items():
    if len(v) > 1: print("clash", v, k[:3])
views = {}
for d in tr+ho: views.setdefault(view(d), []).append(d.name)
print("distinct views alone", len(views))
goals = {}
for d in tr+ho: goals.setdefault(d.goal, []).append(d.name)
print("distinct goals", len(goals)); print([v for v in goals.values() if len(v)>1])
