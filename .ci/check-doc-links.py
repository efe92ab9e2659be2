#!/usr/bin/env python3
"""Checks that every relative link in every *.md of a repository resolves:
the file (or directory) exists, and a #anchor names a heading of the target
markdown file (GitHub-style slugs, duplicates suffixed -1, -2, ...).
Usage: check-doc-links.py [ROOT] (default: the current folder; a git
repository: its tracked *.md, else every *.md below ROOT); exit 1 if a link
is broken."""
import os, re, subprocess, sys, unicodedata
from urllib.parse import unquote

root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else ".")
git = subprocess.run(["git", "-C", root, "ls-files", "--full-name", "*.md"],
                     capture_output=True, text=True)
if git.returncode == 0 and os.path.exists(os.path.join(root, ".git")):
    files = git.stdout.split()        # the repository's tracked files
else:                                 # a plain folder (e.g. an installed PREFIX/share/doc/rlgd)
    files = [os.path.relpath(os.path.join(d, f), root)
             for d, _, fs in os.walk(root) for f in fs if f.endswith(".md")]
files = sorted(set(files))

FENCE = re.compile(r"^\s*(```|~~~)")
def strip_code(lines):
    """Lines outside fenced code blocks, with inline code spans blanked."""
    out, fenced = [], False
    for n, line in enumerate(lines, 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if fenced:
            continue
        out.append((n, re.sub(r"`+[^`]*`+", lambda m: " " * len(m.group()), line)))
    return out

def slug(text):
    t = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)   # links, images -> their text
    t = re.sub(r"<[^>]+>", "", t)                          # html tags
    t = t.replace("`", "").replace("*", "").replace("_", "_")
    t = t.strip().lower()
    t = "".join(c for c in t if c in " -_" or unicodedata.category(c)[0] in "LMN")
    return t.replace(" ", "-")

anchors_cache = {}
def anchors(path):
    if path not in anchors_cache:
        seen, out = {}, set()
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
        fenced = False
        for line in lines:
            if FENCE.match(line):
                fenced = not fenced
                continue
            m = None if fenced else re.match(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$", line)
            if m:
                s = slug(m.group(2))
                k = seen.get(s, 0)
                out.add(s if k == 0 else f"{s}-{k}")
                seen[s] = k + 1
        for m in re.finditer(r'<a\s+(?:name|id)="([^"]+)"', "\n".join(lines)):
            out.add(m.group(1))
        anchors_cache[path] = out
    return anchors_cache[path]

LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFDEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(\s|$)")
bad = checked = 0
for md in files:
    path = os.path.join(root, md)
    with open(path, encoding="utf-8") as f:
        lines = f.read().splitlines()
    for n, line in strip_code(lines):
        targets = [m.group(1) for m in LINK.finditer(line)]
        m = REFDEF.match(line)
        if m:
            targets.append(m.group(1))
        for t in targets:
            if re.match(r"^[a-z][a-z0-9+.-]*:", t, re.I):   # http:, https:, mailto:, file:
                continue
            checked += 1
            file_part, _, frag = t.partition("#")
            target = os.path.normpath(os.path.join(os.path.dirname(path), unquote(file_part))) if file_part else path
            err = None
            if not target.startswith(root + os.sep) and target != root:
                err = "outside the repository"
            elif not os.path.exists(target):
                err = "no such file"
            elif frag and target.endswith(".md") and frag not in anchors(target):
                err = f"no heading #{frag} in {os.path.relpath(target, root)}"
            if err:
                bad += 1
                print(f"{md}:{n}: {t}: {err}")
print(f"{len(files)} markdown files, {checked} relative links, {bad} broken")
sys.exit(1 if bad else 0)
