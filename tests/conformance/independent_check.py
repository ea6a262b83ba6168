#!/usr/bin/env python3
"""An independent check of the conformance vectors, written from docs/format.md §13 alone.

It decodes the video tracks with the ffmpeg/ffprobe programs (no facecast code) and computes
every figure of tests/conformance/vectors/vectors.txt the way §13 defines it:

- lossless vectors: displacement_md5 and texture_md5 (§13.1); mesh_md5 is not recomputed;
- lossy vectors (§13.2): mask_md5, and the displacement RMS and peak error (mm) and the
  texture PSNR (dB) against the decoded frames of a lossless vector of the same set.

The texture of a lossy vector is converted to RGB twice: by libswscale through ffmpeg with the
reference decoder's flags (§4.1), which must reproduce the figures the bounds were written from
(bound = 1.25 x RMS, 1.25 x peak, PSNR - 0.5 dB), and by the formula of §4.1 in plain Python,
which must pass the bounds. Exit status 0 only if every check passes.

    independent_check.py VECTORS_DIR
"""
import functools
import hashlib
import math
import os
import struct
import subprocess
import sys
import tempfile

SWS_FLAGS = 'bicubic+accurate_rnd+bitexact'  # SWS_BICUBIC | SWS_ACCURATE_RND | SWS_BITEXACT
MAX_CODE = (1 << 24) - 1
# The bounds are printed with 4 decimals (mm) and 2 decimals (dB).
MM_TOLERANCE = 0.00006
DB_TOLERANCE = 0.02


@functools.lru_cache(maxsize=None)
def probe(path, stream, entry):
    out = subprocess.run(['ffprobe', '-v', 'error', '-select_streams', 'v:%d' % stream,
                          '-show_entries', 'stream=' + entry, '-of', 'csv=p=0', path],
                         check=True, capture_output=True, text=True).stdout
    return out.strip()


@functools.lru_cache(maxsize=None)
def decode(path, stream, pix_fmt, frame_bytes):
    """The decoded pictures of video track `stream` as raw `pix_fmt` frames (a tuple)."""
    out = subprocess.run(['ffmpeg', '-v', 'error', '-i', path, '-map', '0:v:%d' % stream,
                          '-sws_flags', SWS_FLAGS, '-f', 'rawvideo', '-pix_fmt', pix_fmt, '-'],
                         check=True, capture_output=True).stdout
    if len(out) % frame_bytes:
        raise ValueError('%s track %d: %d bytes is not a whole number of %d-byte frames' %
                         (path, stream, len(out), frame_bytes))
    return tuple(out[k:k + frame_bytes] for k in range(0, len(out), frame_bytes))


def luma_plane(path, stream, width, height):
    """The luma samples of a gray or 4:2:0 track, as decoded (no conversion): (frames, bytes)."""
    fmt = probe(path, stream, 'pix_fmt')
    bytes_per_sample = 1 if fmt in ('gray', 'yuv420p', 'yuvj420p') else 2
    planes = 1 if fmt.startswith('gray') else 1.5
    size = int(width * height * bytes_per_sample * planes)
    luma = width * height * bytes_per_sample
    return [f[:luma] for f in decode(path, stream, fmt, size)], bytes_per_sample


def code(distance_mm, step):
    """§3.1 encoding rule: round half to even, clamped to 1 .. 2^24 - 1."""
    q = distance_mm / step
    if not q >= 0.5:
        return 1
    q = round(q)
    return max(1, min(q, MAX_CODE))


def keys_cubic(x, a=-0.6):
    x = abs(x)
    if x < 1:
        return (a + 2) * x ** 3 - (a + 3) * x ** 2 + 1
    if x < 2:
        return a * x ** 3 - 5 * a * x ** 2 + 8 * a * x - 4 * a
    return 0.0


def clip8(value):
    return min(max(math.floor(value + 0.5), 0), 255)


def yuv420_to_rgb(frame, width, height):
    """§4.1's formula: BT.601 limited range, chroma repeated across each pair of columns and
    interpolated vertically by Keys' cubic at chroma position (y - 0.5) / 2."""
    cw, ch = (width + 1) // 2, (height + 1) // 2
    y_plane = frame[:width * height]
    u_plane = frame[width * height:width * height + cw * ch]
    v_plane = frame[width * height + cw * ch:]
    out = bytearray(width * height * 3)
    for y in range(height):
        position = (y - 0.5) / 2
        base = math.floor(position)
        taps = [(min(max(base + t, 0), ch - 1), keys_cubic(position - (base + t)))
                for t in (-1, 0, 1, 2)]
        cb_row = [clip8(sum(w * u_plane[r * cw + i] for r, w in taps)) for i in range(cw)]
        cr_row = [clip8(sum(w * v_plane[r * cw + i] for r, w in taps)) for i in range(cw)]
        for x in range(width):
            luma = 255 / 219 * (y_plane[y * width + x] - 16)
            cb, cr = cb_row[x // 2] - 128, cr_row[x // 2] - 128
            k = (y * width + x) * 3
            out[k] = clip8(luma + 1.596027 * cr)
            out[k + 1] = clip8(luma - 0.391762 * cb - 0.812968 * cr)
            out[k + 2] = clip8(luma + 2.017232 * cb)
    return bytes(out)


def read_header(path):
    """Map and texture sizes: the sizes of the first two video tracks (§8.2)."""
    width, height = (int(v) for v in probe(path, 0, 'width,height').split(','))
    tex_w, tex_h = (int(v) for v in probe(path, 1, 'width,height').split(','))
    return width, height, tex_w, tex_h


def parse_varint(data, pos):
    value, shift = 0, 0
    while True:
        byte = data[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, pos


def protobuf_fields(data):
    """{field number: [raw values]} of one protobuf message (varint, fixed64, bytes, fixed32)."""
    fields, pos = {}, 0
    while pos < len(data):
        key, pos = parse_varint(data, pos)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, pos = parse_varint(data, pos)
        elif wire == 1:
            value, pos = data[pos:pos + 8], pos + 8
        elif wire == 2:
            length, pos = parse_varint(data, pos)
            value, pos = data[pos:pos + length], pos + length
        elif wire == 5:
            value, pos = data[pos:pos + 4], pos + 4
        else:
            raise ValueError('unsupported protobuf wire type %d' % wire)
        fields.setdefault(number, []).append(value)
    return fields


def stream_header(path):
    """Quantisation (field 4) of the StreamHeader attachment (§8.6), dumped by ffmpeg."""
    with tempfile.TemporaryDirectory() as folder:
        subprocess.run(['ffmpeg', '-v', 'error', '-dump_attachment:t', '', '-i',
                        os.path.abspath(path)], cwd=folder, capture_output=True)
        name = os.path.join(folder, 'facecast-stream-header.pb')
        with open(name, 'rb') as f:
            header = protobuf_fields(f.read())
    quantisation = protobuf_fields(header[4][0])

    def double(field):
        return struct.unpack('<d', quantisation[field][0])[0] if field in quantisation else 0.0

    return {'range_mm': double(2), 'bits': quantisation.get(3, [0])[0],
            'window_min_mm': double(4), 'window_max_mm': double(5),
            'packing': quantisation.get(1, [0])[0]}


def lossless_digest(path):
    width, height, tex_w, tex_h = read_header(path)
    displacement = decode(path, 0, 'rgb24', width * height * 3)
    texture = decode(path, 1, 'rgb24', tex_w * tex_h * 3)
    d, t = hashlib.md5(), hashlib.md5()
    for frame in displacement:
        d.update(frame)
    for frame in texture:
        t.update(frame)
    return {'frames': str(len(displacement)), 'displacement_md5': d.hexdigest(),
            'texture_md5': t.hexdigest()}, displacement, texture


def lossy_figures(path, reference_maps, reference_textures, formula):
    header = stream_header(path)
    width, height, tex_w, tex_h = read_header(path)
    step = header['range_mm'] / MAX_CODE
    bits = header['bits']
    w0, w1 = header['window_min_mm'], header['window_max_mm']
    window_step = (w1 - w0) / ((1 << bits) - 1)
    samples, sample_bytes = luma_plane(path, 0, width, height)
    masks, _ = luma_plane(path, 2, width, height)
    if formula:
        yuv_bytes = tex_w * tex_h + 2 * ((tex_w + 1) // 2) * ((tex_h + 1) // 2)
        textures = [yuv420_to_rgb(f, tex_w, tex_h) for f in decode(path, 1, 'yuv420p', yuv_bytes)]
    else:
        textures = decode(path, 1, 'rgb24', tex_w * tex_h * 3)
    if not len(samples) == len(masks) == len(textures) == len(reference_maps):
        raise ValueError('%s: frame counts differ from the reference vector' % path)
    mask_md5 = hashlib.md5()
    squares, compared, peak, mismatches = 0.0, 0, 0.0, 0
    texture_squares, texture_samples = 0, 0
    for k, frame in enumerate(samples):
        valid = bytes(1 if m >= 128 else 0 for m in masks[k])
        mask_md5.update(valid)
        reference = reference_maps[k]
        for p in range(width * height):
            q_ref = (reference[3 * p] << 16) | (reference[3 * p + 1] << 8) | reference[3 * p + 2]
            if bool(valid[p]) != (q_ref != 0):
                mismatches += 1
                continue
            if not valid[p]:
                continue
            c = frame[p] if sample_bytes == 1 else frame[2 * p] | (frame[2 * p + 1] << 8)
            q = code(w0 + c * window_step, step)
            error = abs(q * step - q_ref * step)
            squares += error * error
            peak = max(peak, error)
            compared += 1
        for a, b in zip(textures[k], reference_textures[k]):
            texture_squares += (a - b) * (a - b)
        texture_samples += len(textures[k])
    mse = texture_squares / texture_samples
    return {'frames': len(samples), 'mask_md5': mask_md5.hexdigest(),
            'rms_mm': math.sqrt(squares / compared) if compared else 0.0, 'peak_mm': peak,
            'psnr_db': 10 * math.log10(255 * 255 / mse) if mse > 0 else 99.0,
            'mask_mismatches': mismatches}


def main(argv):
    if len(argv) != 2:
        print(__doc__)
        return 2
    folder = argv[1]
    vectors = []
    with open(os.path.join(folder, 'vectors.txt')) as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith('#'):
                continue
            words = line.split()
            if words[0] != 'vector':
                print('malformed line: ' + line)
                return 1
            vectors.append((words[1], dict(w.split('=', 1) for w in words[2:])))
    failures = 0
    reference = None  # decoded frames of the first lossless vector: the encoder's input
    for name, expected in vectors:
        if 'displacement_md5' not in expected:
            continue
        digest, maps, textures = lossless_digest(os.path.join(folder, name))
        bad = [key for key in digest if expected.get(key) != digest[key]]
        print('%s %s: frames=%s displacement_md5=%s texture_md5=%s%s' % (
            'FAIL' if bad else 'PASS', name, digest['frames'], digest['displacement_md5'],
            digest['texture_md5'], ' (differs: %s)' % ', '.join(bad) if bad else ''))
        failures += bool(bad)
        if reference is None:
            reference = (maps, textures)
    for name, expected in vectors:
        if 'max_rms_mm' not in expected:
            continue
        if reference is None:
            print('FAIL %s: no lossless vector to take the reference frames from' % name)
            failures += 1
            continue
        if not probe(os.path.join(folder, name), 2, 'codec_name'):
            # A bi-level mask (codec 6, §3.3) rides on the texture blocks and is no video track
            # ffmpeg decodes; this checker does not implement that coder yet.
            print('SKIP %s: bi-level mask (§3.3), not decoded by this checker' % name)
            continue
        bounds = {key: float(expected[key]) for key in ('max_rms_mm', 'max_peak_mm', 'min_psnr_db')}
        for formula in (False, True):
            got = lossy_figures(os.path.join(folder, name), reference[0], reference[1], formula)
            problems = []
            if str(got['frames']) != expected.get('frames'):
                problems.append('frames %d != %s' % (got['frames'], expected.get('frames')))
            if got['mask_md5'] != expected.get('mask_md5'):
                problems.append('mask_md5 %s != %s' % (got['mask_md5'], expected.get('mask_md5')))
            if got['mask_mismatches']:
                problems.append('%d mask pixels differ from the reference' % got['mask_mismatches'])
            if formula:
                # The formula of §4.1 must pass the bounds.
                if got['rms_mm'] > bounds['max_rms_mm']:
                    problems.append('rms above bound')
                if got['peak_mm'] > bounds['max_peak_mm']:
                    problems.append('peak above bound')
                if got['psnr_db'] < bounds['min_psnr_db']:
                    problems.append('psnr below bound')
            else:
                # libswscale with the reference flags must reproduce the written bounds.
                if abs(1.25 * got['rms_mm'] - bounds['max_rms_mm']) > MM_TOLERANCE:
                    problems.append('1.25 x rms %.5f != bound' % (1.25 * got['rms_mm']))
                if abs(1.25 * got['peak_mm'] - bounds['max_peak_mm']) > MM_TOLERANCE:
                    problems.append('1.25 x peak %.5f != bound' % (1.25 * got['peak_mm']))
                if abs(got['psnr_db'] - 0.5 - bounds['min_psnr_db']) > DB_TOLERANCE:
                    problems.append('psnr - 0.5 dB %.3f != bound' % (got['psnr_db'] - 0.5))
            print('%s %s (%s): rms %.4f mm (bound %.4f), peak %.4f mm (bound %.4f), texture '
                  'PSNR %.2f dB (bound %.2f)%s' % (
                      'FAIL' if problems else 'PASS', name,
                      'texture by the formula of 4.1' if formula else 'texture by libswscale',
                      got['rms_mm'], bounds['max_rms_mm'], got['peak_mm'], bounds['max_peak_mm'],
                      got['psnr_db'], bounds['min_psnr_db'],
                      ': ' + '; '.join(problems) if problems else ''))
            failures += bool(problems)
    print('%d failure(s)' % failures)
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
