"""test_check_layering.py — the layering rule fails on a planted upward include in every form, in the script and
in the compiler.

  /usr/bin/python3 tests/scripts/test_check_layering.py <source dir> <build dir>

Script: a copy of the tree's sources (no git, so the script lists files itself) passes scripts/check-layering.sh;
then, one at a time, a file of model/ (and of tests/model/) includes trainer/train.h quoted, in angle brackets,
spaced (`# include`, indented), and relative ("../trainer/train.h"); an MPI or HDF5 include is planted outside
its home; docs/architecture.md's "may include" column is changed; a Note is cited that nothing defines; a type
name is defined in two headers. Each must fail the script naming the planted file and line.
Compiler: for every floor, the compile command of one of its sources in <build dir>/compile_commands.json
preprocesses a file that includes a header of every floor it may include (must succeed), then one that includes a
header of a floor above it, quoted and angled (must fail: file not found), and <mpi.h> outside comm/.
Exit 1 on the first failed expectation.
"""
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile

SRC, BUILD = sys.argv[1], sys.argv[2]
failures = []


def expect(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def floors():
    """{floor: (folder, [builds on])} from cmake/floors.cmake, and the closure {floor: set it may include}."""
    out = subprocess.run(["cmake", "-P", os.path.join(SRC, "cmake/floors.cmake")], check=True, capture_output=True,
                         text=True, cwd=SRC).stdout
    table = {}
    for line in out.splitlines():
        parts = line.split()
        if parts:
            table[parts[0]] = (parts[1], parts[2:])
    closure = {}
    for name in table:
        seen, todo = set(), [name]
        while todo:
            x = todo.pop()
            if x not in seen:
                seen.add(x)
                todo += table[x][1]
        closure[name] = seen
    return table, closure


TABLE, MAY = floors()
expect(len(TABLE) >= 9, f"cmake/floors.cmake lists the floors ({', '.join(TABLE)})")


# ---- the script ---------------------------------------------------------------------------------------------
def copy_tree(dst):
    files = subprocess.run(["git", "-C", SRC, "ls-files", "-co", "--exclude-standard"], check=True,
                           capture_output=True, text=True).stdout.split()
    for f in files:
        if f.endswith((".h", ".cpp", ".md", ".cmake", ".sh")) and os.path.isfile(os.path.join(SRC, f)):
            os.makedirs(os.path.dirname(os.path.join(dst, f)) or dst, exist_ok=True)
            shutil.copy(os.path.join(SRC, f), os.path.join(dst, f))


def run_script(root):
    p = subprocess.run(["bash", os.path.join(root, "scripts/check-layering.sh"), root], capture_output=True, text=True)
    return p.returncode, p.stdout + p.stderr


def plant_all(root, plants):
    """plants: (path, text, expected output, what). Appends each text to its file (a file of its own, or the end
    of an existing one), runs the script once, and requires every expected piece in its output; restores."""
    saved = {}
    for path, text, _, _ in plants:
        full = os.path.join(root, path)
        if full not in saved:
            saved[full] = open(full).read() if os.path.exists(full) else None
        with open(full, "a") as f:
            f.write(text)
    rc, out = run_script(root)
    for path, _, piece, what in plants:
        expect(rc != 0 and piece in out, f"script fails on {what} ({path})")
    if failures:
        print(out)
    for full, old in saved.items():
        if old is None:
            os.remove(full)
        else:
            with open(full, "w") as f:
                f.write(old)


with tempfile.TemporaryDirectory() as root:
    copy_tree(root)
    rc, out = run_script(root)
    expect(rc == 0, "script passes the unplanted tree" + ("" if rc == 0 else ":\n" + out))
    up = "trainer/train.h"
    plants = []
    for form, line in [("quoted", f'#include "{up}"\n'), ("angle", f"#include <{up}>\n"),
                       ("spaced", f'#  include "{up}"\n'), ("indented_angle", f"  # include <{up}>\n"),
                       ("relative", '#include "../trainer/train.h"\n')]:
        path = f"model/planted_{form}.cpp"
        plants.append((path, line, path + ":1:", f"a {form} upward include"))
    # a test file is held to its library too, and the last line of an existing file is found
    n = len(open(os.path.join(root, "tests/model/test_layers_grad.cpp")).read().splitlines()) + 1
    plants += [
        ("tests/model/test_layers_grad.cpp", f"#include <{up}>\n", f"tests/model/test_layers_grad.cpp:{n}:",
         "an angle upward include in a test"),
        ("data/planted_mpi.cpp", "#include <mpi.h>\n", "data/planted_mpi.cpp:1: includes mpi.h: only comm/",
         "<mpi.h> outside comm/"),
        ("eval/planted_detail.cpp", '#include "comm/mpi_detail.h"\n', "eval/planted_detail.cpp:1: includes comm/mpi",
         "comm/mpi_detail.h outside comm/"),
        ("eval/planted_hdf5.cpp", "#include <hdf5.h>\n", "eval/planted_hdf5.cpp:1: includes hdf5.h",
         "<hdf5.h> outside data/hdf5_util.h"),
        ("model/planted_note.cpp", "// see Note [Nowhere defined]\n", "Note [Nowhere defined] is cited",
         "a Note cited and defined nowhere"),
        ("trainer/planted.h", "struct ObjectiveConfig {\n  int x;\n};\n", "type ObjectiveConfig is defined in 2",
         "a type name defined in two headers"),
    ]
    plant_all(root, plants)
    # the docs' table against the floors
    doc = os.path.join(root, "docs/architecture.md")
    text = open(doc).read()
    row = re.search(r"^\| `jwm_envs` \| `eval/envs/` \| base \|", text, re.M)
    expect(row is not None, "docs/architecture.md has the envs row the script checks")
    with open(doc, "w") as f:
        f.write(text.replace("| `jwm_envs` | `eval/envs/` | base |", "| `jwm_envs` | `eval/envs/` | base, model |"))
    rc, out = run_script(root)
    expect(rc != 0 and "envs may include 'base'" in out, "script fails on a wrong 'may include' in the docs")
    with open(doc, "w") as f:
        f.write(text)
    # ... and the docs against a changed table: envs building on model makes the unchanged docs wrong
    fl = os.path.join(root, "cmake/floors.cmake")
    ftext = open(fl).read()
    with open(fl, "w") as f:
        f.write(ftext.replace("jwm_floor(envs    eval/envs  base)", "jwm_floor(envs    eval/envs  model)"))
    rc, out = run_script(root)
    expect(rc != 0 and "envs may include 'base, model'" in out, "script fails when the floors change and the docs do not")


# ---- the compiler -------------------------------------------------------------------------------------------
def command_for(folder):
    """argv of the compile command of one source in `folder` (not in a subfolder of another floor)."""
    other = [TABLE[n][0] for n in TABLE if TABLE[n][0] != folder and TABLE[n][0].startswith(folder + "/")]
    for e in json.load(open(os.path.join(BUILD, "compile_commands.json"))):
        rel = os.path.relpath(e["file"], SRC)
        if rel.startswith(folder + "/") and not any(rel.startswith(o + "/") for o in other):
            argv = shlex.split(e["command"]) if "command" in e else list(e["arguments"])
            out, skip = [], False
            for a in argv:
                if skip:
                    skip = False
                elif a in ("-o", "-c", "-MF", "-MT", "-MQ"):
                    skip = True
                elif a in ("-MD", "-MMD") or a == e["file"] or os.path.basename(a) == "ccache":
                    pass
                else:
                    out.append(a)
            return out, e["directory"]
    return None, None


def header_of(folder):
    """A header of the floor, or None (tools/ has none)."""
    d = os.path.join(SRC, folder)
    hs = sorted(f for f in os.listdir(d) if f.endswith(".h"))
    return folder + "/" + hs[0] if hs else None


def preprocess(argv, cwd, text):
    with tempfile.TemporaryDirectory() as d:
        src = os.path.join(d, "planted.cpp")  # outside the tree: only the include path can find our headers
        with open(src, "w") as f:
            f.write(text)
        p = subprocess.run(argv + ["-E", "-o", os.devnull, src], cwd=cwd, capture_output=True, text=True)
        return p.returncode, p.stderr


for name, (folder, _) in TABLE.items():
    argv, cwd = command_for(folder)
    expect(argv is not None, f"compile_commands.json has a source of {name} ({folder}/)")
    if argv is None:
        continue
    allowed = "".join(f'#include "{header_of(TABLE[x][0])}"\n' for x in sorted(MAY[name]) if header_of(TABLE[x][0]))
    rc, err = preprocess(argv, cwd, allowed)
    expect(rc == 0, f"{name}: its own and lower floors' headers compile" + ("" if rc == 0 else ":\n" + err[-2000:]))
    for above in sorted(set(TABLE) - MAY[name]):
        h = header_of(TABLE[above][0])
        if h is None:
            continue
        for form in (f'#include "{h}"\n', f"#include <{h}>\n", f'#  include "{h}"\n'):
            rc, err = preprocess(argv, cwd, form)
            expect(rc != 0 and "No such file or directory" in err and h in err,
                   f"{name}: {form.strip()} does not compile" + ("" if rc != 0 else " (it did)"))
    if name != "comm":
        rc, err = preprocess(argv, cwd, "#include <mpi.h>\n")
        expect(rc != 0 and "mpi.h" in err, f"{name}: <mpi.h> is not on its include path")

if failures:
    print(f"test_check_layering: {len(failures)} expectation(s) failed")
    sys.exit(1)
print("test_check_layering: ok")
