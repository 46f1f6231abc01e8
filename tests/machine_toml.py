"""A minimal TOML writer for machine data in tests (tables of inline tables): the tests edit a
shipped machine file's data and write it back to load a variant."""


def dump_machine_toml(d: dict) -> str:
    """TOML text of machine data: [section] tables of ``key = { value = ..., unit = ..., ... }``."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)

    lines = []

    def table(prefix, t):
        lines.append(f"[{prefix}]")
        for k, v in t.items():
            if isinstance(v, dict) and "value" in v:
                lines.append(f"{k} = {{ " + ", ".join(f"{a} = {val(b)}" for a, b in v.items()) + " }")
            elif not isinstance(v, dict):
                lines.append(f"{k} = {val(v)}")
        for k, v in t.items():
            if isinstance(v, dict) and "value" not in v:
                table(f"{prefix}.{k}", v)

    for k, v in d.items():
        table(k, v)
    return "\n".join(lines) + "\n"
