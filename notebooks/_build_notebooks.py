"""Regenerate the notebooks (outputs stripped): python notebooks/_build_notebooks.py"""
from pathlib import Path

import nbformat as nbf
def nb(cells):
    n = nbf.v4.new_notebook()
    out = []
    for kind, src, *tags in cells:
        c = nbf.v4.new_markdown_cell(src) if kind == "md" else nbf.v4.new_code_cell(src)
        if tags:
            c.metadata["tags"] = tags[0]
        out.append(c)
    n.cells = out
    n.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return n

world = nb([
("md", "# 01 · The world\n\nOffice domains, map files, vision and memory, exact distances and the naive planner $\\pi_0$.\nEverything is batched: `B` robots, each in its own domain (see the glossary in `torchnav/__init__.py`)."),
("code", "# parameters (the tests run this notebook with smaller values)\nN_MAPS = 20\nSEED = 0", ["parameters"]),
("code", "%matplotlib inline\nfrom pathlib import Path\n\nimport matplotlib.pyplot as plt\nimport torch\n\nimport torchnav  # first: it sets torch's threads for its small ops (see torchnav's docstring)\nfrom torchnav import (EnvConfig, domain_results, draw_domain, format_table, make_world, naive_rollout, office,\n                      reset, shortest_path, step, summarize)\nfrom torchnav.world.env import vision_offsets\n\nREPO = Path(torchnav.__file__).resolve().parents[1]  # the clone torchnav was installed from (pip install -e)"),
("md", "## Generated office maps\n`office(n, seed)` is the built-in default domain set: map `i` depends only on `(seed, i)`."),
("code", "domains = office(n=N_MAPS, seed=SEED)\nd = domains[0]\nprint(d.name, d.shape, 'start', d.start, 'goal', d.goal)\nfig, ax = plt.subplots(figsize=(5, 5))\ndraw_domain(ax, d.occupied, d.start, d.goal, title=d.name)\nplt.show()", ["figure"]),
("md", "## Real maps from files\nMoving AI `.map` (+ `.map.scen`), plain ASCII and ROS YAML + PGM all load into the same `Domain` record."),
("code", "from torchnav import load, parse_ascii\nshared = REPO.parent / 'shared' / 'maps'  # the benchmark maps, where the project's workspace has them\nreal = load(shared / 'office' / 'willow_garage.map') if shared.exists() else None\ntiny = parse_ascii('''S...#\n.##.#\n....G''')\nprint(tiny.shape, tiny.start, tiny.goal)\nif real is not None:\n    print(real.name, real.shape, real.start, real.goal)"),
("md", "## Vision and memory\nThe default vision is the paper's formula as written, $dr^2 + dc^2 \\le r$ (21 cells at $r = 5$); `vision='disk'` gives $dr^2 + dc^2 \\le r^2$ (81 cells)."),
("code", "print(len(vision_offsets(5, 'paper')), 'cells (paper rule),', len(vision_offsets(5, 'disk')), 'cells (disk)')\nworld = make_world(domains[:1])\nstate, seen = reset(world)\nfor a in [0] * 15:\n    state, seen = step(world, state, torch.tensor([a]))\nplt.imshow(state.memory[0].numpy(), cmap='coolwarm', vmin=-1, vmax=1)\nplt.title('memory after 15 forwards: -1 free, 0 unknown, +1 occupied'); plt.colorbar(); plt.show()", ["figure"]),
("md", "## Exact distances and the shortest path\n`world.true_dist [B, H, W, 4]` is the state-space distance to the goal (turns count); `|p*|` is its value at the start state."),
("code", "p_star = shortest_path(world, 0)\nprint('|p*| =', int(world.pstar[0]), '=', len(p_star) - 1, 'actions')"),
("md", "## The naive planner on the whole set (the paper's Figure 2)"),
("code", "world = make_world(domains)\nstate, traj = naive_rollout(world, record=True)\nres = domain_results(world, state)\nprint(format_table(res, summarize(res)))"),
("code", "b = 0\nfig, ax = plt.subplots(figsize=(6, 6))\ndraw_domain(ax, domains[b].occupied, domains[b].start, domains[b].goal,\n            paths=[{'path': traj[:, b].numpy(), 'label': 'naive', 'color': 'tab:red'},\n                   {'path': shortest_path(world, b), 'label': 'shortest', 'color': 'tab:blue'}],\n            title=f\"{domains[b].name}: C = {res[b]['cost']:.2f}\")\nplt.show()", ["figure"]),
("md", "## Paper vision vs disk vision"),
("code", "for vision in ('paper', 'disk'):\n    w = make_world(domains, EnvConfig(radius=5, vision=vision))\n    s, _ = naive_rollout(w)\n    print(vision, {k: round(v, 3) for k, v in summarize(domain_results(w, s)).items()})"),
])

policy = nb([
("md", "# 02 · The policy model\n\nPredicates are tensor feature extractors, genes are an alpha matrix plus action indices, fusion rules are batched tensor ops."),
("code", "# parameters\nN_MAPS = 4\nSEED = 0", ["parameters"]),
("code", "%matplotlib inline\nfrom dataclasses import replace\n\nimport matplotlib.pyplot as plt\nimport torch\n\nimport torchnav  # first: it sets torch's threads for its small ops\nfrom torchnav import (Rollout, dense_conditions, describe, domain_results, draw_domain, empty_pool, fuse_max, fuse_vote,\n                      make_world, naive_pool, office, predicate_set, rollout_pool, seed_naive, summarize)\nfrom torchnav.policy.genes import sample_alpha"),
("md", "## Predicates\nThe `paper` set is the paper's experiment model: B0 (vision per cell, position, heading, goal) plus the naive action, dead end, distance and obstacles ahead/left/right."),
("code", "domains = office(n=N_MAPS, seed=SEED)\nworld = make_world(domains)\npset = predicate_set('paper', 100, 100, radius=5)\nprint(pset)\nprint(pset.n, 'predicates; families:', {k: (s.stop - s.start) for k, s in pset.slices.items()})\nprint(pset.names[-10:])"),
("code", "ro = Rollout(world, pset, naive_pool(pset))\nobs = ro.observation()\nb = pset(obs)            # [B, n], every value in [-1, 1]\nheur = slice(pset.slices['naive'].start, pset.n)\nfor name, v in zip(pset.names[heur], b[0, heur].tolist()):\n    print(f'{name:18s} {v:+.2f}')"),
("md", "## Genes and conditions\nA pool holds `alpha [P, G, n]`, `action [P, G]`, `weight`, `age`, `alive`, `active`. The 3 naive genes make the policy exactly $\\pi_0$."),
("code", "gen = torch.Generator().manual_seed(0)\npool = seed_naive(empty_pool(1, 8, pset.spec()), pset.names)\nallowed = torch.zeros(pset.n, dtype=torch.bool); allowed[heur] = True\nextra = sample_alpha(gen, 5, pset.n, n_terms=3, allowed=allowed)\npool = replace(pool, alpha=torch.cat([pool.alpha[:, :3], extra[None]], 1),\n               action=torch.tensor([[0, 1, 2, 0, 1, 2, 0, 1]]),\n               weight=torch.tensor([[1.0, 1.0, 1.0, 0.3, 0.2, 0.5, 0.1, 0.4]]),\n               alive=torch.ones(1, 8, dtype=torch.bool), active=torch.ones(1, 8, dtype=torch.bool))\nprint(describe(pool, pset.names, k=8))"),
("code", "ro = Rollout(world, pset, pool)\nobs = ro.observation()\nc_fast = ro.cond(obs)                      # [P, R, G] incremental / factored\nc_dense = dense_conditions(pset, pool, obs)  # reference: full b @ alpha^T\nprint('max |fast - dense| =', float((c_fast - c_dense).abs().max()))"),
("md", "## Fusion\n$\\pi_1$ takes the action of the gene with the largest $w_g c_g$; $\\pi_2$ takes the action with the largest weighted mean of positive votes."),
("code", "a1, responsible = fuse_max(c_fast, pool.weight, pool.action, pool.active)\na2, scores = fuse_vote(c_fast, pool.weight, pool.action, pool.active)\nprint('pi_1 actions', a1.tolist(), 'responsible genes', responsible.tolist())\nprint('pi_2 actions', a2.tolist())\nprint('pi_2 scores (forward, left, right) of robot 0:', scores[0, 0].tolist())"),
("md", "## Rolling out a fixed pool"),
("code", "for name, p in (('naive', naive_pool(pset)), ('naive + 5 random genes', pool)):\n    s, _ = rollout_pool(world, pset, p, 'vote')\n    print(f'{name:24s}', {k: round(v, 3) for k, v in summarize(domain_results(world, s)).items()})"),
("md", "## The naive path beside the pool's\nThe same domain, the naive pool ($\\pi_0$) on the left and the pool with the 5 random genes on the right: where the paths part, a random gene outvoted the naive one."),
("code", "fig, axes = plt.subplots(1, 2, figsize=(11, 5.5))\nd = domains[0]\nfor ax, (name, p, color) in zip(axes, (('naive pool (pi_0)', naive_pool(pset), 'tab:red'), ('naive + 5 random genes', pool, 'tab:green'))):\n    s, traj = rollout_pool(world, pset, p, 'vote', record=True)\n    r = domain_results(world, s)[0]\n    draw_domain(ax, d.occupied, d.start, d.goal, paths=[{'path': traj[:, 0].numpy(), 'label': name, 'color': color}],\n                title=f\"{name}: C = {r['cost']:.2f}\" + ('' if r['success'] else ' (failed: the step cap)'))\nplt.show()", ["figure"]),
])

training = nb([
("md", "# 03 · Training\n\nA training run of the three potentials side by side, its TensorBoard logs, the learning curves and the learned paths against naive and shortest."),
("code", "# parameters (the tests use a tiny run)\nCONFIG = 'quick'   # a built-in run file (torchnav/configs/NAME.toml) or the path of one\nOVERRIDES = []\nRUNS = 'runs'       # relative to the working directory, as for the torchnav command\nRUN_NAME = 'notebook-quick'\nTUNE_ROUNDS = 4\nCOVER_GENERATIONS = 8", ["parameters"]),
("code", "%matplotlib inline\nfrom pathlib import Path\n\nimport matplotlib.pyplot as plt\n\nimport torchnav  # first: it sets torch's threads for its small ops\nfrom torchnav import Trainer, describe, draw_domain, load_config, make_world, naive_rollout, prepare_run_dir, shortest_path\n\nCONFIGS = Path(torchnav.__file__).resolve().parent / 'configs'  # the run files shipped with the package\nCONFIG = CONFIGS / f'{CONFIG}.toml' if (CONFIGS / f'{CONFIG}.toml').exists() else Path(CONFIG)\nRUNS = Path(RUNS).resolve()\nprint('config', CONFIG)\nprint('runs are written to', RUNS)"),
("code", "cfg = load_config(CONFIG, OVERRIDES)\nrun_dir = prepare_run_dir(Path(RUNS) / RUN_NAME, resume=False, overwrite=True)\ntrainer = Trainer(cfg, run_dir)\nhistory = trainer.train(callback=lambda m: print(m['generation'], {k: round(v['mean_cost'], 3) for k, v in m['pools'].items()}))"),
("md", "## TensorBoard\nIn Jupyter: `%load_ext tensorboard` then `%tensorboard --logdir` with the runs folder printed above. Here we read the same event files back."),
("code", "from tensorboard.backend.event_processing.event_accumulator import EventAccumulator\nea = EventAccumulator(str(run_dir)); ea.Reload()\nprint(sorted(t for t in ea.Tags()['scalars'] if t.startswith('cost/mean')))"),
("md", "## Learning curves (the paper's Figure 4)"),
("code", "fig, ax = plt.subplots(figsize=(6, 4))\nfor name in history[0]['pools']:\n    g = [m['generation'] for m in history]\n    mean = [m['pools'][name]['mean_cost'] for m in history]\n    std = [m['pools'][name]['std_cost'] for m in history]\n    ax.errorbar(g, mean, yerr=std, label=name, capsize=3)\nax.set_xlabel('generation'); ax.set_ylabel('cost C'); ax.legend(); plt.show()", ["figure"]),
("md", "## The evolved genes"),
("code", "for p, spec in enumerate(cfg.pools):\n    print(spec.name); print(describe(trainer.pool, trainer.pset.names, k=5, p=p)); print()"),
("md", "## Learned paths against naive and shortest"),
("code", "doms = trainer.train_domains[:1]\nres = trainer.evaluate(doms, record=True)\nworld = make_world(doms, cfg.env, shape=trainer.shape)\n_, naive_traj = naive_rollout(world, record=True)\nfig, ax = plt.subplots(figsize=(6, 6))\npaths = [{'path': naive_traj[:, 0].numpy(), 'label': 'naive'}, {'path': shortest_path(world, 0), 'label': 'shortest'}]\npaths += [{'path': r['trajectory'][:, 0].numpy(), 'label': name} for name, r in res.items()]\ndraw_domain(ax, doms[0].occupied, doms[0].start, doms[0].goal, paths=paths)\nplt.show()", ["figure"]),
("md", "## Did the genes change anything? Deviations from $\\pi_0$\nA pool acts differently from the naive planner only on the steps where its action differs from $\\pi_0$. `deviation_rate` is the share of such steps in a generation (TensorBoard `learn/deviation_rate/<pool>`); 0 means the genes, whatever they are, never changed a single action."),
("code", "for m in history:\n    print(m['generation'], {k: f\"{100 * v['deviation_rate']:.2f}%\" for k, v in m['pools'].items()})"),
("md", "## The covering learner: one map, the frozen pool\nThe rules above are the paper's as written; they return to $\\pi_0$. The default learner of `configs/paper.toml` and `configs/single.toml` adds XCS-style covering with state keys (`docs/model.md`, section 6b): where an action wasted steps under the pool's own potential, a *keyed* gene for that state (on this floor, as the robot knows it) votes for the best action. A user gets the **frozen** pool (`torchnav eval RUN`); the trainer evaluates it every `frozen_every` generations next to the live learning episodes, which also test new corrections. One map, a few generations (the full run: `torchnav train --config configs/single.toml`)."),
("code", "scfg = load_config(CONFIGS / 'single.toml', [f'generations={COVER_GENERATIONS}', 'frozen_every=1', 'eval_every=0', 'paths_every=0'])\ncover = Trainer(scfg)   # no run folder: nothing is written\nch = cover.train()\nfor m in ch:\n    print(m['generation'], {k: (round(v['mean_cost'], 3), round(v['frozen']['mean_cost'], 3), v['covering_genes']) for k, v in m['pools'].items()})\nprint('(live C, frozen C, covering genes) per pool; naive:', round(ch[0]['pools']['classical']['mean_cost'], 3))"),
("code", "print(describe(cover.pool, cover.pset.names, k=3, p=0))   # the supervised pool: the 3 seeds, then the keyed genes\nheld = cover.evaluate(cover.heldout_domains)\nprint({k: round(r['summary']['mean_cost'], 3) for k, r in held.items()}, 'on the held-out maps: no key fires there')"),
("md", "## Gradient-tuned alpha\n`torchnav.learn.gradient` relaxes $\\pi_2$ into a softmax over soft vote scores and tunes alpha with Adam on the true-map regret of each action, over the states the hard policy visits (DAgger rounds). It starts from the naive seeds plus a few genes per action. The command-line version is `torchnav tune --config configs/tune.toml`."),
("code", "from dataclasses import replace\nfrom torchnav import Tuner\ntcfg = replace(cfg, pools=cfg.pools[:1], tune=replace(cfg.tune, rounds=TUNE_ROUNDS))\ntuner = Tuner(tcfg, prepare_run_dir(Path(RUNS) / (RUN_NAME + '-tune'), resume=False, overwrite=True))\nth = tuner.run(callback=lambda m: print(m['round'], {k: (round(v['mean_cost'], 3), v['loss_end']) for k, v in m['pools'].items()}))\nprint(describe(tuner.best, tuner.pset.names, k=6))"),
])
for name, n in (("01_world", world), ("02_policy", policy), ("03_training", training)):
    nbf.write(n, Path(__file__).resolve().parent / f"{name}.ipynb")

