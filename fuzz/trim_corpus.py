#!/usr/bin/env python3
"""Keep the committed corpus small: the seeds plus the N fuzzer-found inputs
that add the most coverage edges (greedy set cover), see docs/fuzzing.md.

`cargo fuzz cmin` keeps every input that adds a feature (over a thousand files
for the gcs target); this keeps the best N of them. It reads the control file
of a set-cover merge, which lists every input's full feature set:

    cargo +nightly fuzz run -a gcs work/tmp corpus/gcs work/gcs -- \
        -set_cover_merge=1 -use_counters=0 -merge_control_file=work/gcs.ctl
    python3 trim_corpus.py work/gcs.ctl corpus/gcs 277

and copies the chosen inputs into the seed folder (named by their SHA-1, as
libFuzzer names them). Prints the edges covered by the seeds, by the kept set
and by everything.
"""

import hashlib
import os
import shutil
import sys


def main():
    ctl_path, seed_dir, budget = sys.argv[1], sys.argv[2], int(sys.argv[3])
    lines = open(ctl_path).read().split("\n")
    n = int(lines[0])
    paths = lines[2 : 2 + n]
    feats = {}
    for line in lines[2 + n :]:
        parts = line.split()
        if parts and parts[0] == "FT":
            feats[int(parts[1])] = set(map(int, parts[2:]))
    every = set().union(*feats.values()) if feats else set()
    seed_abs = os.path.abspath(seed_dir)
    seeds = {i for i, p in enumerate(paths) if os.path.dirname(os.path.abspath(p)) == seed_abs}
    have = set().union(*(feats.get(i, set()) for i in seeds))
    print(f"{n} inputs, {len(seeds)} seeds covering {len(have)} of {len(every)} edges")
    cand = [i for i in range(n) if i not in seeds and i in feats]
    size = {i: os.path.getsize(paths[i]) for i in cand}
    chosen = []
    while len(chosen) < budget:
        best, gain = None, 0
        for i in cand:
            g = len(feats[i] - have)
            if g > gain or (g == gain and g > 0 and size[i] < size[best]):
                best, gain = i, g
        if gain == 0:
            break
        chosen.append(best)
        have |= feats[best]
        cand.remove(best)
    for i in chosen:
        data = open(paths[i], "rb").read()
        dest = os.path.join(seed_dir, hashlib.sha1(data).hexdigest())
        if not os.path.exists(dest):
            shutil.copyfile(paths[i], dest)
    kept = len(seeds) + len(chosen)
    print(f"kept {len(chosen)} found inputs: {kept} files covering {len(have)} of {len(every)} edges")


if __name__ == "__main__":
    main()
