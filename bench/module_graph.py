#!/usr/bin/env python3
"""Import cycles between the modules of one crate: `python3 bench/module_graph.py
crates/reinbot-model/src [-v]` prints each strongly connected set of modules (a circle of
`use crate::…` imports, comments and tests left out); -v also prints every module's imports."""
import re,os,sys,itertools
root=sys.argv[1]
mods={}
for dp,dn,fn in os.walk(root):
    for f in fn:
        if f.endswith('.rs'):
            p=os.path.join(dp,f); rel=os.path.relpath(p,root)
            m=rel[:-3].split('/')[0]
            if m in('lib',):continue
            if m.endswith('/mod'): m=m[:-4]
            src="\n".join(l for l in open(p).read().split("\n") if not l.strip().startswith("//"))
            # strip tests module
            i=src.find('#[cfg(test)]')
            if i>=0: src=src[:i]
            deps=set(re.findall(r'crate::(\w+)',src))
            # use crate::{a, b::..}
            for grp in re.findall(r'crate::\{([^}]*)\}',src,re.S):
                deps|=set(re.findall(r'(?:^|[,{\s])(\w+)(?:::|\s*,|\s*$|\s*\})',grp))
            deps.discard(m)
            mods.setdefault(m,set()).update(deps)
allm=set(mods)
for k in mods: mods[k]&=allm
# SCCs
idx={};low={};st=[];on=set();sccs=[];c=[0]
sys.setrecursionlimit(10000)
def sc(v):
    idx[v]=low[v]=c[0];c[0]+=1;st.append(v);on.add(v)
    for w in mods[v]:
        if w not in idx: sc(w);low[v]=min(low[v],low[w])
        elif w in on: low[v]=min(low[v],idx[w])
    if low[v]==idx[v]:
        s=[]
        while True:
            w=st.pop();on.discard(w);s.append(w)
            if w==v:break
        sccs.append(s)
for v in mods:
    if v not in idx: sc(v)
for s in sccs:
    if len(s)>1: print("cycle:",sorted(s))
if '-v' in sys.argv:
    for k in sorted(mods): print(k,'->',sorted(mods[k]))
