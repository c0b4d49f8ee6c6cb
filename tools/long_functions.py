#!/usr/bin/env python3
"""Lists the C++ functions whose bodies run over N lines.

    tools/long_functions.py [--over N] PATH...

PATH: source files or folders (searched recursively for .cpp, .cc, .h, .hpp). Prints one
line per function, longest first: file:line (of the function's name), the body's length
in lines (those between the opening and the closing brace) and the function's name.
A brace-matching heuristic, not a parser: comments, string and character literals and
preprocessor lines are blanked first; a brace block at namespace or class scope whose head
ends in a parameter list (with any qualifiers, a trailing return type or a constructor's
initialiser list) is a function, and lambdas count towards the function they are in.
Exit status 0 whether or not any were found (1 on a usage error).
"""

import argparse
import os
import re
import sys

EXTENSIONS = (".cpp", ".cc", ".cxx", ".h", ".hpp")

# What may follow a parameter list before a function body.
QUALIFIERS = re.compile(r"\)\s*(?:(?:const|volatile|noexcept(?:\s*\([^()]*\))?|override|final|mutable|&&|&)\s*)*"
                        r"(?:->\s*[^{};]+)?$")
INIT_LIST = re.compile(r"\)\s*(?:noexcept\s*)?:(?!:)")
CONTROL = re.compile(r"^(?:if|for|while|switch|catch|do|else|return)\b")


def blank(text):
    """The text with comments, literals and preprocessor lines replaced by spaces (newlines kept)."""
    out = []
    i, n = 0, len(text)
    line_start = True
    while i < n:
        c = text[i]
        if line_start and c == "#" or (line_start and c in " \t" and text[i:].lstrip(" \t").startswith("#")):
            # A preprocessor line, with its continuations.
            j = i
            while j < n:
                k = text.find("\n", j)
                if k < 0:
                    k = n
                if k > 0 and text[k - 1] == "\\":
                    j = k + 1
                    continue
                break
            out.append(re.sub(r"[^\n]", " ", text[i:k]))
            i = k
            continue
        if c == "\n":
            out.append(c)
            i += 1
            line_start = True
            continue
        line_start = False
        if text.startswith("//", i):
            k = text.find("\n", i)
            k = n if k < 0 else k
            out.append(" " * (k - i))
            i = k
        elif text.startswith("/*", i):
            k = text.find("*/", i + 2)
            k = n if k < 0 else k + 2
            out.append(re.sub(r"[^\n]", " ", text[i:k]))
            i = k
        elif c == "R" and text.startswith('R"', i) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'R"([^()\\ ]{0,16})\(', text[i:])
            if not m:
                out.append(c)
                i += 1
                continue
            end = text.find(")" + m.group(1) + '"', i + m.end())
            k = n if end < 0 else end + len(m.group(1)) + 2
            out.append(re.sub(r"[^\n]", " ", text[i:k]))
            i = k
        elif c == '"' or (c == "'" and not (i > 0 and (text[i - 1].isalnum() or text[i - 1] == "_"))):
            j = i + 1
            while j < n and text[j] != c and text[j] != "\n":
                j += 2 if text[j] == "\\" else 1
            k = min(j + 1, n)
            out.append(re.sub(r"[^\n]", " ", text[i:k]))
            i = k
        else:
            out.append(c)
            i += 1
    return "".join(out)


def matching_brace(text, i):
    """Index of the brace closing the one at i."""
    depth = 0
    for j in range(i, len(text)):
        if text[j] == "{":
            depth += 1
        elif text[j] == "}":
            depth -= 1
            if depth == 0:
                return j
    return len(text) - 1


def function_name(head):
    paren = head.find("(")
    if paren < 0:
        return "?"
    m = re.search(r"((?:[A-Za-z_~][\w]*\s*(?:<[^()]*>)?\s*::\s*)*(?:operator\s*\S+?|~?[A-Za-z_]\w*))\s*$", head[:paren])
    return re.sub(r"\s+", "", m.group(1)) if m else "?"


def functions(text):
    """(name, line of the name, body lines) of each function in the blanked text."""
    found = []
    head_start = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in ";}":
            head_start = i + 1
            i += 1
            continue
        if c != "{":
            i += 1
            continue
        head = text[head_start:i].strip()
        close = matching_brace(text, i)
        flat = re.sub(r"\s+", " ", head)
        is_function = bool(QUALIFIERS.search(flat)) or (INIT_LIST.search(flat) and flat.endswith("}"))
        if head and not is_function and (INIT_LIST.search(flat) or flat.endswith("=") or re.search(r"[\w>\]]$", flat)
                                          and not re.search(r"\b(?:namespace|class|struct|union|enum)\b|^extern\b", flat)):
            # A brace initialiser (a member's in an initialiser list, or a variable's): part of the head.
            i = close + 1
            continue
        if is_function and not CONTROL.match(flat):
            name_at = head_start + (len(text[head_start:i]) - len(text[head_start:i].lstrip()))
            paren = text.find("(", name_at, i)
            line = text.count("\n", 0, paren if paren >= 0 else name_at) + 1
            body = text.count("\n", i, close) - 1
            found.append((function_name(flat), line, max(body, 0)))
            i = close + 1
            head_start = i
            continue
        # A namespace, class, struct, enum or extern block: look inside it.
        head_start = i + 1
        i += 1
    return found


def sources(paths):
    for p in paths:
        if os.path.isdir(p):
            for root, dirs, files in os.walk(p):
                dirs.sort()
                for f in sorted(files):
                    if f.endswith(EXTENSIONS):
                        yield os.path.join(root, f)
        elif os.path.isfile(p):
            yield p
        else:
            print(f"long_functions.py: no such file or folder: {p}", file=sys.stderr)
            sys.exit(1)


def main():
    parser = argparse.ArgumentParser(description="Lists the C++ functions whose bodies run over N lines.")
    parser.add_argument("--over", type=int, default=80, metavar="N", help="body lines above which a function is listed (80)")
    parser.add_argument("paths", nargs="+", metavar="PATH", help="source files or folders")
    args = parser.parse_args()
    rows = []
    for path in sources(args.paths):
        with open(path, encoding="utf-8", errors="replace") as f:
            text = blank(f.read())
        for name, line, length in functions(text):
            if length > args.over:
                rows.append((length, f"{path}:{line}", name))
    rows.sort(key=lambda r: (-r[0], r[1]))
    for length, where, name in rows:
        print(f"{where}\t{length}\t{name}")


if __name__ == "__main__":
    main()
