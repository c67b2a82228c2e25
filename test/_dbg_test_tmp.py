import sys; sys.path.insert(0, "/work/main/test")
from test_node import *
from test_node import _window
def test_dbg(stream):
    for n in ("loads_node","loads_js"):
        ms=stream.loads[n]; st=[stamp_ns(m.header.stamp) for m in ms]
        d=np.diff(st); print(n, len(ms), "gaps", np.unique(d, return_counts=True), "first valid", next(i for i,m in enumerate(ms) if m.valid))
    k = {stamp_ns(m.header.stamp): m for m in stream.loads["loads_node"] if m.valid}
    j = {stamp_ns(m.header.stamp): m for m in stream.loads["loads_js"] if m.valid}
    t0=max(min(k),min(j))
    common = sorted(s for s in set(k) & set(j))
    a = np.array([k[s].lift_coefficient for s in common]); b = np.array([j[s].lift_coefficient for s in common])
    tt=(np.array(common)-t0)*1e-9/PERIOD
    amp=np.abs(a).max()
    for c in range(0, int(tt[-1])+1):
        m=(tt>=c)&(tt<c+1)
        if m.any(): print(c, np.abs(a-b)[m].max()/amp, (np.abs(a-b)/np.abs(a))[m].max())
    print("kin-first stamps", min(stamp_ns(m.header.stamp) for m in stream.loads["loads_node"]), min(stamp_ns(m.header.stamp) for m in stream.loads["loads_js"]))
