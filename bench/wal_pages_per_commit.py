#!/usr/bin/env python3
"""Which b-trees each transaction of a recorder database writes (issue 13, README "Card wear").

Reads a copy of a database and its WAL (copy both while the writer runs, the WAL last:
`cp t.sqlite DIR/ && cp t.sqlite-wal DIR/`), splits the WAL into its transactions (the
frames up to each commit frame; SQLite's WAL format, sqlite.org/fileformat2.html section 4),
and names each page a transaction wrote by `dbstat` (table or index, leaf / internal /
overflow). Prints, over the last N transactions of at least MIN_PAGES pages (the batch
commits; the writer's maintenance steps between them are smaller), the pages a
transaction wrote per b-tree and page kind: what a commit writes beyond its rows.

    python3 bench/wal_pages_per_commit.py DIR/t.sqlite [--last 200] [--min-pages 5]
"""
import argparse
import collections
import json
import sqlite3
import struct


def transactions(wal: bytes):
    magic, _version, page_size, _seq, salt1, salt2, _c1, _c2 = struct.unpack(">IIIIIIII", wal[:32])
    if magic not in (0x377F0682, 0x377F0683):
        raise SystemExit("not a WAL file")
    off, current, done = 32, [], []
    while off + 24 + page_size <= len(wal):
        page, commit, s1, s2 = struct.unpack(">IIII", wal[off : off + 16])
        if (s1, s2) != (salt1, salt2):
            break  # frames of an earlier generation of the WAL
        current.append(page)
        if commit:
            done.append(current)
            current = []
        off += 24 + page_size
    return page_size, done


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("db")
    ap.add_argument("--last", type=int, default=200)
    ap.add_argument("--min-pages", type=int, default=5)
    args = ap.parse_args()
    with open(args.db + "-wal", "rb") as f:
        page_size, txs = transactions(f.read())
    conn = sqlite3.connect(f"file:{args.db}?mode=ro", uri=True)
    owner = {p: (n, t) for p, n, t in conn.execute("SELECT pageno, name, pagetype FROM dbstat")}
    chosen = [t for t in txs if len(t) >= args.min_pages][-args.last :]
    counts = collections.Counter()
    for tx in chosen:
        for page in set(tx):
            counts[owner.get(page, ("(free or new)", ""))] += 1
    n = max(len(chosen), 1)
    rows = [{"btree": b, "kind": k, "pages_per_transaction": round(c / n, 2)} for (b, k), c in counts.most_common()]
    print(json.dumps({"page_size": page_size, "transactions": len(chosen), "pages": rows}, indent=1))


if __name__ == "__main__":
    main()
