#!/usr/bin/env python3
"""Import circles between the modules of a Rust crate.

`python3 tools/modcycles.py CRATE/src [DEPTH]` reads every .rs file under
CRATE/src, takes each module's references to its siblings (`crate::a::b`,
`super::x`, `use crate::{a, b}`; comments and `#[cfg(test)] mod tests { .. }`
blocks left out, since doc links and test helpers are not the design),
collapses modules to their first DEPTH path segments (default 1: the crate's
top-level modules) and prints every strongly connected component of more than
one module, then the count. Exit status 1 when there is a cycle.

Why a script and not a crate: cargo-modules needs nightly rustdoc JSON here;
a reference graph from the source text is enough to keep the layering honest
(tests/python/test_architecture.py runs it on every crate).
"""
import re, sys, os, itertools
src = sys.argv[1]
mods = {}
for root, _, files in os.walk(src):
    for f in files:
        if not f.endswith('.rs'): continue
        p = os.path.join(root, f)
        rel = os.path.relpath(p, src)[:-3].split(os.sep)
        if rel[-1] == 'mod': rel = rel[:-1]
        if rel in (['lib'], ['main']): rel = []
        name = '::'.join(rel)
        text = open(p).read()
        # strip #[cfg(test)] mod tests { ... } crudely: cut at '#[cfg(test)]\nmod tests'
        m = re.search(r'#\[cfg\(test\)\]\s*mod tests\s*\{', text)
        if m: text = text[:m.start()]
        text = re.sub(r'(?m)^\s*//.*$', '', text)
        mods[name] = (rel, text)
def resolve(rel, path):
    parts = path.split('::')
    if parts[0] == 'crate': base = []; parts = parts[1:]
    elif parts[0] == 'super': base = rel[:-1]; parts = parts[1:]
    elif parts[0] == 'self': base = rel; parts = parts[1:]
    else: return None
    while parts and parts[0] == 'super': base = base[:-1]; parts = parts[1:]
    full = base + parts
    # longest prefix that is a module
    for k in range(len(full), 0, -1):
        n = '::'.join(full[:k])
        if n in mods: return n
    return None
edges = {}
for name, (rel, text) in mods.items():
    deps = set()
    for m in re.finditer(r'\b((?:crate|super|self)(?:::[A-Za-z_][A-Za-z0-9_]*)+)', text):
        d = resolve(rel, m.group(1))
        if d is not None and d != name and not d.startswith(name + '::') and not name.startswith(d + '::'):
            deps.add(d)
    # use crate::{a, b::c}
    for m in re.finditer(r'use\s+crate::\{([^;]*)\};', text, re.S):
        for item in re.split(r',', m.group(1)):
            item = item.strip().split('::')[0].strip('{} \n')
            if item and item in mods and item != name: deps.add(item)
    edges[name] = deps
# collapse to the level given by argv[2] depth (default 1)
depth = int(sys.argv[2]) if len(sys.argv) > 2 else 1
def top(n): return '::'.join(n.split('::')[:depth]) if n else '(root)'
g = {}
for a, ds in edges.items():
    for d in ds:
        ta, td = top(a), top(d)
        if ta != td: g.setdefault(ta, set()).add(td)
# Tarjan SCC
index = {}; low = {}; st = []; on = set(); out = []; i = [0]
def sc(v):
    index[v] = low[v] = i[0]; i[0] += 1; st.append(v); on.add(v)
    for w in g.get(v, ()):
        if w not in index: sc(w); low[v] = min(low[v], low[w])
        elif w in on: low[v] = min(low[v], index[w])
    if low[v] == index[v]:
        c = []
        while True:
            w = st.pop(); on.discard(w); c.append(w)
            if w == v: break
        if len(c) > 1: out.append(c)
sys.setrecursionlimit(10000)
for v in list(g): 
    if v not in index: sc(v)
for c in out:
    print('cycle:', ' '.join(sorted(c)))
    for a in sorted(c):
        print('   ', a, '->', ' '.join(sorted(x for x in g.get(a, ()) if x in c)))
print(len(out), 'cycles')
sys.exit(1 if out else 0)
