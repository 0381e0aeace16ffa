import sys, torch
ck = torch.load(sys.argv[1] + "/checkpoint.pt", weights_only=True)
h = ck["history"]
names = list(h[0]["pools"])
for n in names:
    fr = [m["pools"][n].get("frozen", {}).get("mean_cost") for m in h]
    live = [m["pools"][n]["mean_cost"] for m in h]
    succ = [m["pools"][n].get("frozen", {}).get("success_rate") for m in h]
    held = [(m["generation"], round(m["pools"][n]["heldout"]["mean_cost"], 3), m["pools"][n]["heldout"]["success_rate"]) for m in h if "heldout" in m["pools"][n]]
    b = ck["best"][[i for i, x in enumerate(names) if x == n][0]]
    keys = [m["pools"][n].get("covering_genes") for m in h]
    print(f"{n:14s} frozen " + " ".join(f"{x:.3f}" if x is not None else "  -  " for x in fr))
    print(f"{'':14s} live   " + " ".join(f"{x:.3f}" for x in live))
    print(f"{'':14s} keys {keys[-1]} best gen {b['generation']} {b['mean_cost']:.4f} final {fr[-1]:.4f} succ {succ[-1]} held {held[-1] if held else None} dev {h[-1]['pools'][n]['deviation_rate']:.4f}")
