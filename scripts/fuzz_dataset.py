#!/usr/bin/env python3
"""Mutation fuzzing of `tunnelsam odometry` (or `batch`) on a dataset folder.

Each run copies the dataset, applies one seeded random edit -- IMU / lidar index CSV lines
deleted, duplicated, swapped, cut or given absurd values; PCD headers changed; PCD bodies
truncated, zeroed, filled with random bytes or NaN floats; calibration YAML lines edited --
and runs the command in its own process. Every run must end with exit code 0 (and a finite
trajectory) or 2 (an error message); anything else -- a signal, a hang, a NaN in the output --
is reported and the mutated dataset kept as crash_<i>/ for reproduction. Found so far: one
gyro value of -1e308 in imu0/data.csv made the window allocate without bound (fixed:
imu.max_gyro / max_accel).

Usage: python3 scripts/fuzz_dataset.py DATASET WORKDIR [--runs N] [--seed S]
       [--command odometry|batch] [--max-duration SECONDS]
A 7 s cut of a simulated flight (about 70 scans) takes ~2 s per run.
"""
import argparse
import glob
import os
import random
import shutil
import struct
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
BIN = os.path.join(HERE, '..', 'build', 'apps', 'tunnelsam')
VALUES = ['nan', '-1', '0', '1e308', '-1e308', 'inf', 'x', '', '1e-320',
          '999999999999999999999', '-0', '1,2']


def mutate_text(path, rng):
    lines = open(path).read().split('\n')
    desc = []
    for _ in range(rng.randint(1, 3)):
        if not lines:
            break
        k = rng.randrange(len(lines))
        op = rng.choice(['delete', 'value', 'duplicate', 'swap', 'cut', 'delete-range'])
        if op == 'delete':
            del lines[k]
        elif op == 'duplicate':
            lines.insert(k, lines[k])
        elif op == 'swap' and k + 1 < len(lines):
            lines[k], lines[k + 1] = lines[k + 1], lines[k]
        elif op == 'cut':
            lines[k] = lines[k][:rng.randrange(len(lines[k]) + 1)]
        elif op == 'delete-range':
            del lines[k:k + rng.randint(10, 400)]
        else:
            sep = ',' if ',' in lines[k] else ':'
            parts = lines[k].split(sep)
            parts[rng.randrange(len(parts))] = rng.choice(VALUES)
            lines[k] = sep.join(parts)
        desc.append(f'{op}@{k + 1}')
    open(path, 'w').write('\n'.join(lines))
    return ' '.join(desc)


def mutate_pcd(path, rng, header):
    b = bytearray(open(path, 'rb').read())
    if header:
        head = b[:300].split(b'\n')
        k = rng.randrange(min(11, len(head)))
        words = head[k].split(b' ')
        if len(words) > 1:
            words[rng.randrange(1, len(words))] = rng.choice(
                [b'0', b'-5', b'99999999', b'abc', b'1e9', b'ascii', b'binary_compressed', b'F'])
        head[k] = b' '.join(words)
        b = b'\n'.join(head) + b[300:]
        desc = f'header line {k + 1}'
    else:
        op = rng.choice(['truncate', 'random-bytes', 'zero', 'empty', 'nan-floats'])
        if op == 'truncate':
            b = b[:rng.randrange(len(b))]
        elif op == 'random-bytes':
            for _ in range(50):
                b[rng.randrange(len(b))] = rng.randrange(256)
        elif op == 'zero':
            b = bytearray(len(b))
        elif op == 'empty':
            b = bytearray()
        else:
            for _ in range(500):
                p = rng.randrange(300, len(b) - 4)
                b[p:p + 4] = struct.pack('<f', float('nan'))
        desc = op
    open(path, 'wb').write(b)
    return desc


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('dataset')
    ap.add_argument('workdir')
    ap.add_argument('--runs', type=int, default=40)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--command', default='odometry', choices=['odometry', 'batch'])
    ap.add_argument('--max-duration', type=float, default=0)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    os.makedirs(a.workdir, exist_ok=True)
    pcds = sorted(glob.glob(os.path.join(a.dataset, 'mav0', 'lidar0', 'data', '*.pcd')))
    texts = sorted(glob.glob(os.path.join(a.dataset, 'mav0', '*', 'data.csv')) +
                   glob.glob(os.path.join(a.dataset, 'calib', '*.yaml')) +
                   [os.path.join(a.dataset, 'dataset.yaml')])
    if not pcds or not texts:
        sys.exit(f'{a.dataset}: not a dataset folder (no mav0/lidar0/data/*.pcd)')
    counts, bad = {}, []
    work, out = os.path.join(a.workdir, 'case'), os.path.join(a.workdir, 'out')
    for i in range(a.runs):
        shutil.rmtree(work, ignore_errors=True)
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(a.dataset, work)
        kind = rng.choice(['text', 'text', 'pcd', 'pcd', 'pcd header'])
        if kind == 'text':
            f = rng.choice(texts)
            target = os.path.join(work, os.path.relpath(f, a.dataset))
            desc = f'{os.path.relpath(f, a.dataset)}: ' + mutate_text(target, rng)
        else:
            f = rng.choice(pcds)
            target = os.path.join(work, os.path.relpath(f, a.dataset))
            desc = f'{os.path.relpath(f, a.dataset)}: ' + mutate_pcd(target, rng,
                                                                    kind == 'pcd header')
        cmd = [BIN, a.command, work, '--out', out]
        if a.max_duration > 0:
            cmd += ['--max-duration', str(a.max_duration)]
        try:
            r = subprocess.run(cmd, capture_output=True, timeout=300)
            code, tail = r.returncode, (r.stdout + r.stderr)[-300:].decode(errors='replace')
        except subprocess.TimeoutExpired:
            code, tail = 'timeout', ''
        counts[code] = counts.get(code, 0) + 1
        problem = None
        if code not in (0, 2):
            problem = f'exit {code}'
        elif code == 0:
            tum = os.path.join(out, 'trajectory.tum')
            text = open(tum).read().lower() if os.path.exists(tum) else ''
            if 'nan' in text or 'inf' in text:
                problem = 'non-finite trajectory'
        if problem:
            keep = os.path.join(a.workdir, f'crash_{i}')
            shutil.rmtree(keep, ignore_errors=True)
            shutil.copytree(work, keep)
            bad.append((i, desc, problem, tail))
        print(f'{i:4d} exit {code}: {desc}', flush=True)
    print('exit codes:', counts)
    for i, desc, problem, tail in bad:
        print(f'PROBLEM run {i} ({desc}): {problem}\n{tail}')
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
