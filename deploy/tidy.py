#!/usr/bin/env python3
"""Runs clang-tidy over the project's translation units, fast enough for CI.

clang-tidy's matchers walk the whole AST of a translation unit, headers
included, so on this codebase most of its time goes into Eigen, Ceres, gRPC
and GoogleTest, the same for every file (20-50 s per file, about 30 min for the
tree on 2 cores). Checked together, the sources of one folder share that cost:
each group is one generated file that #includes its sources, compiled with the
union of their flags, and findings are reported against the real file and line
(every project file is a "header" of the group, hence the header filter).

Sources that do not compile together (two files define the same internal
helper, say) are found first with a cheap clang++ -fsyntax-only of the group:
the files its errors name move to a next group, until every group compiles. A
single file is always checked on its own, with its own flags. So the result is the same set
of findings as file-by-file, at a fraction of the time.

Usage: tidy.py --clang-tidy BIN --build DIR --root DIR --jobs N FILE...
Prints the findings (file:line:col: warning: message [check]) relative to the
root, once each, and exits 1 when there is any, 2 when a file cannot be checked.
"""
import argparse
import concurrent.futures
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile

FINDING = re.compile(r"^(/[^:]+):(\d+):(\d+): (warning|error): (.*) \[([^\]]+)\]$")
# Flags that name the output or the input, or only affect code generation or
# warnings: dropped from a group's command line.
DROP_WITH_ARG = {"-o", "-c", "-MF", "-MT", "-MQ"}
KEEP_PREFIXES = ("-I", "-isystem", "-D", "-U", "-std=", "-include", "-f", "-pthread")
MAX_GROUP = 12


def command_of(entry):
    if "arguments" in entry:
        return list(entry["arguments"])
    return shlex.split(entry["command"])


def flags_of(entry):
    """The preprocessor and language flags of one compile command."""
    args = command_of(entry)[1:]
    flags, i = [], 0
    while i < len(args):
        a = args[i]
        if a in DROP_WITH_ARG:
            i += 2
            continue
        if a in ("-isystem", "-include", "-I", "-D", "-U") and i + 1 < len(args):
            flags += [a, args[i + 1]]
            i += 2
            continue
        if a.startswith(KEEP_PREFIXES) and not a.startswith("-fdiagnostics"):
            flags.append(a)
        i += 1
    return flags


def union(flag_lists):
    out, seen = [], set()
    for flags in flag_lists:
        i = 0
        while i < len(flags):
            item = tuple(flags[i:i + 2]) if flags[i] in ("-isystem", "-include", "-I", "-D",
                                                      "-U") else (flags[i],)
            if item not in seen:
                seen.add(item)
                out += list(item)
            i += len(item)
    return out


class Runner:
    def __init__(self, clang_tidy, clangxx, root, config_file, work):
        self.clang_tidy = clang_tidy
        self.clangxx = clangxx
        self.root = root
        self.config_file = config_file
        self.work = work
        self.count = 0
        # Every project file may hold findings when it is included by a group.
        self.header_filter = "^" + re.escape(root) + "/(core|db|server|client|tests)/"

    def run(self, files, flags_by_file):
        """Findings of `files` checked together; None when they do not compile together."""
        if len(files) == 1:
            source = files[0]
            flags = flags_by_file[source]
        else:
            self.count += 1
            source = os.path.join(self.work, "group%03d.cc" % self.count)
            with open(source, "w") as f:
                for path in files:
                    f.write('#include "%s"\n' % path)
            flags = union(flags_by_file[p] for p in files)
        cmd = [self.clang_tidy, "--quiet", "--config-file=" + self.config_file,
               "--header-filter=" + self.header_filter, source, "--"] + flags
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              universal_newlines=True)
        findings, broken = set(), False
        for line in proc.stdout.splitlines():
            m = FINDING.match(line)
            if not m:
                continue
            if len(files) > 1 and m.group(1) == source:
                continue  # the group file's own #include "x.cc" lines
            if m.group(6) == "clang-diagnostic-error":
                broken = True
            findings.add(line)
        if broken and len(files) > 1:
            return None
        if broken:
            sys.stderr.write("tidy: %s does not compile for clang-tidy:\n%s\n" %
                             (files[0], proc.stdout))
        return findings, broken

    def compiles(self, files, flags_by_file):
        """The files of `files` that break the group: those named by its compile errors."""
        if not self.clangxx or len(files) == 1:
            return []
        self.count += 1
        source = os.path.join(self.work, "syntax%03d.cc" % self.count)
        with open(source, "w") as f:
            for path in files:
                f.write('#include "%s"\n' % path)
        flags = union(flags_by_file[p] for p in files)
        proc = subprocess.run([self.clangxx, "-fsyntax-only", "-w", source] + flags,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              universal_newlines=True)
        if proc.returncode == 0:
            return []
        named = set()
        for line in proc.stdout.splitlines():
            m = re.match(r"^(/[^:]+):\d+:\d+: (fatal )?error:", line)
            if m and os.path.realpath(m.group(1)) in files:
                named.add(os.path.realpath(m.group(1)))
        # An error in a header: no source to blame, so split the group.
        return sorted(named) or files[len(files) // 2:]

    def check(self, files, flags_by_file):
        """Findings of `files`, in as few groups as compile together."""
        findings, broken = set(), False
        while files:
            group, spill = list(files), []
            while True:
                offenders = self.compiles(group, flags_by_file)
                if not offenders:
                    break
                spill += offenders
                group = [f for f in group if f not in offenders]
            result = self.run(group, flags_by_file)
            if result is None:  # clang++ accepted it, clang-tidy did not: file by file
                result = (set(), False)
                for f in group:
                    one = self.run([f], flags_by_file)
                    result = (result[0] | one[0], result[1] or one[1])
            findings |= result[0]
            broken = broken or result[1]
            files = spill
        return findings, broken


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--clang-tidy", required=True)
    parser.add_argument("--build", required=True)
    parser.add_argument("--root", required=True)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--clangxx", default=shutil.which("clang++-14") or shutil.which("clang++"),
                        help="compiler that checks first that a group compiles (parsing is"
                        " cheap; clang-tidy's checks are not)")
    parser.add_argument("--one-by-one", action="store_true",
                        help="check every file on its own (slow; the reference)")
    parser.add_argument("files", nargs="+", help="sources relative to the root")
    args = parser.parse_args()

    root = os.path.realpath(args.root)
    flags_by_file = {}
    for entry in json.load(open(os.path.join(args.build, "compile_commands.json"))):
        path = os.path.realpath(os.path.join(entry["directory"], entry["file"]))
        flags_by_file.setdefault(path, flags_of(entry))
    wanted = [os.path.join(root, f) for f in args.files]
    missing = [f for f in wanted if f not in flags_by_file]
    if missing:
        sys.stderr.write("tidy: not in compile_commands.json: %s\n" % " ".join(missing))
        return 2

    groups = []
    if args.one_by_one:
        groups = [[f] for f in wanted]
    else:
        by_dir = {}
        for f in wanted:
            by_dir.setdefault(os.path.dirname(f), []).append(f)
        for files in by_dir.values():
            for i in range(0, len(files), MAX_GROUP):
                groups.append(files[i:i + MAX_GROUP])
    # The largest groups first, so the two workers finish together.
    groups.sort(key=len, reverse=True)

    findings, broken = set(), False
    with tempfile.TemporaryDirectory(prefix="handclasp-tidy.") as work:
        runner = Runner(args.clang_tidy, args.clangxx, root, os.path.join(root, ".clang-tidy"), work)
        with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
            for group_findings, group_broken in pool.map(
                    lambda g: runner.check(g, flags_by_file), groups):
                findings |= group_findings
                broken = broken or group_broken
    for line in sorted(findings):
        print(line.replace(root + "/", "", 1))
    if broken:
        return 2
    return 1 if findings else 0


if __name__ == "__main__":
    sys.exit(main())
