"""Oracle prototype: pi_0 + a lookup table keyed by hash(origin view, start, goal, state[, view]); covering."""
import sys, time, torch; torch.set_num_threads(1)
from torchnav.office import office
from torchnav.env import make_world, reset, step, EnvConfig, forward_cell
from torchnav.planning import MemoryField
from torchnav.learning import field_at
from torchnav.metrics import domain_results, summarize

def view_vals(world, memory, pos):
    B, H, W = memory.shape
    cells = pos[:, None, :] + world.offsets[None]
    r, c = cells[..., 0], cells[..., 1]
    valid = (r >= 0) & (r < H) & (c >= 0) & (c < W)
    v = memory[torch.arange(B)[:, None], r.clamp(0, H-1), c.clamp(0, W-1)]
    return torch.where(valid, v.long(), torch.ones_like(v.long()))

def succ(world, pos, head):
    ahead, free = forward_cell(world, pos, head)
    fwd = torch.where(free[:, None], ahead, pos)
    return torch.stack([fwd, pos, pos], 1), torch.stack([head, (head+3)%4, (head+1)%4], 1)

def run(world, table, use_view, k_cover, potential="supervised", M=0, cover=True, immediate=False):
    state, seen = reset(world)
    lower = MemoryField(world, state, "free")
    B = world.batch_size
    v0 = tuple(map(tuple, view_vals(world, state.memory, state.pos).tolist()))
    fp = [(tuple(world.start[b].tolist()), int(world.start_heading[b]), tuple(world.goal[b].tolist()), v0[b]) for b in range(B)]
    new = [dict() for _ in range(B)]
    hist = [[] for _ in range(B)]  # (t, key, pos, head)
    fired = 0
    while not bool(state.done.all()):
        naive = lower.naive_actions(state)
        a = naive.clone()
        vv = view_vals(world, state.memory, state.pos).tolist() if use_view else None
        keys = []
        for b in range(B):
            if state.done[b]: keys.append(None); continue
            key = (fp[b], tuple(state.pos[b].tolist()), int(state.heading[b])) + ((tuple(vv[b]),) if use_view else ())
            keys.append(key)
            if key in table:
                a[b] = table[key]; fired += 1
        p3, h3 = succ(world, state.pos, state.heading)
        live = ~state.done
        if potential == "supervised" and cover:
            rho = torch.stack([field_at(world.true_dist, p3[:, i], h3[:, i]) for i in range(3)], 1)
            reg = rho - rho.min(1, keepdim=True).values
            best = rho.argmin(1)
            for b in range(B):
                if live[b] and len(new[b]) < k_cover and reg[b, a[b]] > 0 and keys[b] not in table and keys[b] not in new[b]:
                    new[b][keys[b]] = int(best[b])
                    if immediate:
                        table[keys[b]] = int(best[b]); a[b] = int(best[b])
        if potential == "retrospective" and cover:
            for b in range(B):
                if live[b]: hist[b].append((int(state.steps[b]), keys[b], p3[b], h3[b], int(a[b])))
        state, seen = step(world, state, a)
        lower.update(seen)
        if potential == "retrospective" and cover:
            # settle entries of age M (or all at episode end)
            for b in range(B):
                while hist[b] and (int(state.steps[b]) - hist[b][0][0] >= M or state.done[b]):
                    t, key, p3b, h3b, ab = hist[b].pop(0)
                    rho = torch.tensor([int(lower.dist_t[b, p3b[i, 0], p3b[i, 1], h3b[i]]) for i in range(3)])
                    reg = rho - rho.min()
                    if len(new[b]) < k_cover and reg[ab] > 0 and key not in table and key not in new[b]:
                        new[b][key] = int(rho.argmin())
                        if immediate: table[key] = int(rho.argmin())
    return state, new, fired

if __name__ == "__main__":
    use_view = int(sys.argv[1]); k = int(sys.argv[2]); pot = sys.argv[3]; n = int(sys.argv[4]); imm = int(sys.argv[5]); gens = int(sys.argv[6])
    cfg = EnvConfig()
    tw = make_world(office(n, 0), cfg); hw = make_world(office(20, 1), cfg)
    table = {}
    t0 = time.time()
    for g in range(gens):
        st, new, fired = run(tw, table, use_view, k, pot, M=2*g, immediate=imm)
        sf, _, _ = run(tw, table, use_view, k, pot, cover=False)
        sf = summarize(domain_results(tw, sf))
        s = summarize(domain_results(tw, st))
        for d in new: table.update(d)
        print(g, f"frozen {sf['mean_cost']:.3f} {sf['success_rate']:.2f} C {s['mean_cost']:.3f} succ {s['success_rate']:.2f} table {len(table)} fired {fired} ({time.time()-t0:.0f}s)", flush=True)
    st, _, fired = run(tw, table, use_view, k, pot, cover=False)
    print("final train", summarize(domain_results(tw, st)))
    st, _, fired = run(hw, table, use_view, k, pot, cover=False)
    print("heldout", summarize(domain_results(hw, st)), "fired", fired)
