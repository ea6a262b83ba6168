#!/usr/bin/env python3
"""Checks that the field tables of docs/format.md §5 list exactly the fields of stream.proto.

For each message below, the first table after its section heading whose header is
`| # | field | type | ...` must have one row per field of the message in stream.proto, with
the same number, name and type, and no other rows. Exit status 0 only if all of them match.

    spec_tables_test.py docs/format.md proto/facecast/proto/stream.proto
"""
import re
import sys

# (heading of the section in docs/format.md, message in stream.proto)
TABLES = [
    ('### 5.1 Fields', 'StreamHeader'),
    ('### 5.2 MapGeometry', 'MapGeometry'),
    ('### 5.3 VideoTrack', 'VideoTrack'),
    ('### 5.4 Quantisation', 'Quantisation'),
]


def proto_fields(text, message):
    """{number: (name, type)} of `message`, from its top-level field lines."""
    match = re.search(r'^message\s+%s\s*\{(.*?)^\}' % message, text, re.M | re.S)
    if not match:
        raise ValueError('stream.proto has no message ' + message)
    fields = {}
    for line in match.group(1).splitlines():
        line = line.split('//')[0].strip()
        field = re.match(r'(?:repeated\s+)?([A-Za-z_][\w.]*)\s+(\w+)\s*=\s*(\d+)', line)
        if field:
            fields[int(field.group(3))] = (field.group(2), field.group(1))
    return fields


def doc_fields(text, heading):
    """{number: (name, type)} of the field table after `heading`, and a list of problems."""
    lines = text.splitlines()
    try:
        start = lines.index(heading)
    except ValueError:
        return {}, ['docs/format.md has no heading "%s"' % heading]
    rows, problems, in_table = {}, [], False
    for line in lines[start + 1:]:
        if line.startswith('#'):
            break  # the next section: the table must come before it
        cells = None
        if line.startswith('|'):
            cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if not in_table:
            if cells and cells[:3] == ['#', 'field', 'type']:
                in_table = True
            continue
        if cells is None:
            break  # end of the table
        if set(cells[0]) <= set('-'):
            continue  # the separator row
        name = re.fullmatch(r'`(\w+)`', cells[1])
        if not cells[0].isdigit() or not name:
            problems.append('%s: malformed row: %s' % (heading, line))
            continue
        number = int(cells[0])
        if number in rows:
            problems.append('%s: field %d listed twice' % (heading, number))
        rows[number] = (name.group(1), cells[2])
    if not in_table:
        problems.append('%s: no "| # | field | type |" table' % heading)
    return rows, problems


def main(argv):
    if len(argv) != 3:
        print(__doc__)
        return 2
    with open(argv[1], encoding='utf-8') as f:
        doc = f.read()
    with open(argv[2], encoding='utf-8') as f:
        proto = f.read()
    problems = []
    for heading, message in TABLES:
        expected = proto_fields(proto, message)
        listed, table_problems = doc_fields(doc, heading)
        problems += table_problems
        for number in sorted(set(expected) | set(listed)):
            if number not in listed:
                problems.append('%s: %s field %d `%s` (%s) is missing from the table' % (
                    heading, message, number, *expected[number]))
            elif number not in expected:
                problems.append('%s: the table lists field %d `%s`, which %s does not have' % (
                    heading, number, listed[number][0], message))
            elif listed[number] != expected[number]:
                problems.append('%s: field %d is `%s` (%s) in the table but `%s` (%s) in '
                                'stream.proto' % (heading, number, *listed[number],
                                                  *expected[number]))
        print('%s %s: %d fields in stream.proto, %d rows in "%s"' % (
            'FAIL' if any(p.startswith(heading) for p in problems) else 'PASS', message,
            len(expected), len(listed), heading))
    for problem in problems:
        print('  ' + problem)
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
