"""Turn the shared JSON test vectors into a C header for the firmware's host unit tests.

    python3 tools/gen_c_vectors.py ../test/vectors/protocol_v1.json \
        ../test/vectors/velocity_loop.json -o build/host/vectors.h

The JSON files stay the one source of truth (the Python tests read them too); this only
re-spells them as C initializers, so the C tests need no JSON parser. Frame fields become members
of one struct, named as in the JSON: a renamed field breaks the C build, loudly.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _bytes(name: str, hex_text: str) -> tuple[str, str]:
    data = bytes.fromhex(hex_text)
    if not data:
        return "", "vec_empty"  # a real pointer: memcmp/memcpy with length 0 need one
    body = ", ".join(f"0x{b:02x}" for b in data)
    return f"static const uint8_t {name}[] = {{{body}}};\n", name


def _c_string(text: str) -> str:
    return json.dumps(text)  # a JSON string of ASCII is a valid C string literal


def protocol_part(vectors: dict) -> str:
    out = []
    crc = vectors["crc"]
    out.append(f"#define VEC_CRC_CHECK_INPUT {_c_string(crc['check_input_ascii'])}\n")
    out.append(f"#define VEC_CRC_CHECK 0x{int(crc['check'], 16):04x}u\n")
    out.append(f"#define VEC_INTER_BYTE_TIMEOUT_MS {int(vectors['inter_byte_timeout_ms'])}u\n\n")

    frames = vectors["frames"]
    scalars: list[str] = []
    arrays: list[str] = []
    for f in frames:
        for key, value in f["fields"].items():
            target = arrays if isinstance(value, list) else scalars
            if key not in target:
                target.append(key)
    out.append("typedef struct {\n    const char *name;\n    uint8_t type, seq;\n")
    out.append("    const uint8_t *bytes;\n    uint16_t len;\n")
    out.append("    const uint8_t *payload;\n    uint8_t payload_len;\n    uint16_t crc;\n")
    for key in scalars:
        out.append(f"    bool has_{key};\n    int64_t {key};\n")
    for key in arrays:
        out.append(f"    int64_t {key}[3];\n")
    out.append("} vec_frame_t;\n\n")

    inits = []
    for i, f in enumerate(frames):
        decl, ref = _bytes(f"vec_frame_bytes_{i}", f["hex"])
        out.append(decl)
        pdecl, pref = _bytes(f"vec_frame_payload_{i}", f["payload"])
        out.append(pdecl)
        members = [
            f".name = {_c_string(f['name'])}",
            f".type = {int(f['type_byte'])}",
            f".seq = {int(f['seq'])}",
            f".bytes = {ref}",
            f".len = {len(bytes.fromhex(f['hex']))}",
            f".payload = {pref}",
            f".payload_len = {len(bytes.fromhex(f['payload']))}",
            f".crc = 0x{int(f['crc'], 16):04x}",
        ]
        for key, value in f["fields"].items():
            if isinstance(value, list):
                if len(value) != 3:
                    raise ValueError(f"{f['name']}.{key}: expected 3 values")
                members.append(f".{key} = {{{', '.join(f'{int(v)}LL' for v in value)}}}")
            else:
                members.append(f".has_{key} = true, .{key} = {int(value)}LL")
        inits.append("    {" + ", ".join(members) + "}")
    out.append(f"\n#define VEC_N_FRAMES {len(frames)}u\n")
    out.append("static const vec_frame_t vec_frames[] = {\n" + ",\n".join(inits) + "\n};\n\n")

    out.append(
        "typedef struct {\n    uint8_t type, seq;\n    const uint8_t *payload;\n"
        "    uint8_t payload_len;\n} vec_stream_frame_t;\n\n"
        "typedef struct {\n    uint32_t at_ms;\n    const uint8_t *bytes;\n    uint16_t len;\n"
        "    const vec_stream_frame_t *frames;\n    uint8_t n_frames;\n    uint16_t holding;\n"
        "} vec_step_t;\n\n"
        "typedef struct {\n    const char *name;\n    const vec_step_t *steps;\n"
        "    uint8_t n_steps;\n    uint32_t rx_errors, board_rx_errors;\n} vec_stream_t;\n\n"
    )
    stream_inits = []
    for s, stream in enumerate(vectors["streams"]):
        step_inits = []
        for k, step in enumerate(stream["steps"]):
            decl, ref = _bytes(f"vec_s{s}_step{k}", step["hex"])
            out.append(decl)
            frame_inits = []
            for j, fr in enumerate(step["frames"]):
                pdecl, pref = _bytes(f"vec_s{s}_step{k}_f{j}", fr["payload"])
                out.append(pdecl)
                n = len(bytes.fromhex(fr["payload"]))
                frame_inits.append(f"{{{int(fr['type'])}, {int(fr['seq'])}, {pref}, {n}}}")
            fref = "NULL"
            if frame_inits:
                fref = f"vec_s{s}_step{k}_frames"
                out.append(
                    f"static const vec_stream_frame_t {fref}[] = {{{', '.join(frame_inits)}}};\n"
                )
            step_inits.append(
                f"{{{int(step['at_ms'])}, {ref}, {len(bytes.fromhex(step['hex']))}, {fref}, "
                f"{len(frame_inits)}, {int(step['holding'])}}}"
            )
        out.append(f"static const vec_step_t vec_s{s}_steps[] = {{{', '.join(step_inits)}}};\n")
        stream_inits.append(
            f"    {{{_c_string(stream['name'])}, vec_s{s}_steps, {len(step_inits)}, "
            f"{int(stream['rx_errors'])}, {int(stream['board_rx_errors'])}}}"
        )
    out.append(f"\n#define VEC_N_STREAMS {len(stream_inits)}u\n")
    out.append(
        "static const vec_stream_t vec_streams[] = {\n" + ",\n".join(stream_inits) + "\n};\n\n"
    )
    return "".join(out)


def velocity_part(vectors: dict) -> str:
    out = [
        f"#define VEC_VL_DT_S {float(vectors['dt_s'])!r}\n",
        f"#define VEC_VL_TOLERANCE {float(vectors['tolerance'])!r}\n\n",
        "typedef struct {\n    double target_rad_s, measured_rad_s, duty, integral;\n"
        "    bool saturated, has_gains;\n    uint16_t gains_e4[3];\n} vec_vl_step_t;\n\n"
        "typedef struct {\n    const char *name;\n    uint16_t gains_e4[3];\n"
        "    const vec_vl_step_t *steps;\n    uint16_t n_steps;\n} vec_vl_case_t;\n\n",
    ]
    case_inits = []
    for c, case in enumerate(vectors["cases"]):
        rows = []
        for step in case["steps"]:
            gains = step.get("gains_e4", [0, 0, 0])
            rows.append(
                f"    {{{float(step['target_rad_s'])!r}, {float(step['measured_rad_s'])!r}, "
                f"{float(step['duty'])!r}, {float(step['integral'])!r}, "
                f"{'true' if step['saturated'] else 'false'}, "
                f"{'true' if 'gains_e4' in step else 'false'}, "
                f"{{{gains[0]}, {gains[1]}, {gains[2]}}}}}"
            )
        out.append(f"static const vec_vl_step_t vec_vl_steps_{c}[] = {{\n")
        out.append(",\n".join(rows) + "\n};\n")
        g = case["gains_e4"]
        case_inits.append(
            f"    {{{_c_string(case['name'])}, {{{g[0]}, {g[1]}, {g[2]}}}, vec_vl_steps_{c}, "
            f"{len(rows)}}}"
        )
    out.append(f"\n#define VEC_VL_N_CASES {len(case_inits)}u\n")
    out.append(
        "static const vec_vl_case_t vec_vl_cases[] = {\n" + ",\n".join(case_inits) + "\n};\n"
    )
    return "".join(out)


def render(protocol: dict, velocity: dict) -> str:
    return (
        "/* Generated by firmware/tools/gen_c_vectors.py from test/vectors: do not edit. */\n"
        "#ifndef OMNI_TEST_VECTORS_H\n#define OMNI_TEST_VECTORS_H\n\n"
        "#include <stdbool.h>\n#include <stddef.h>\n#include <stdint.h>\n\n"
        "static const uint8_t vec_empty[1] = {0};\n\n"
        + protocol_part(protocol)
        + velocity_part(velocity)
        + "\n#endif\n"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("protocol", type=Path, help="test/vectors/protocol_v1.json")
    parser.add_argument("velocity", type=Path, help="test/vectors/velocity_loop.json")
    parser.add_argument("-o", "--output", type=Path, required=True)
    args = parser.parse_args(argv)
    text = render(json.loads(args.protocol.read_text()), json.loads(args.velocity.read_text()))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
