"""Users' GLSL: a map or raymarcher file made safe to paste into sdfbench's shaders, and a map's
float64 form for the truth.

A user's file is code: it runs only inside GL (`sdfbench.gl`, a worker process under a time
limit).  Before that it is tokenized (`tokenize`: a real GLSL tokenizer, comments and directives
understood) and checked (`UserGLSL`): it may hold functions, constants, structs and the
preprocessor's ``#define`` and ``#if`` family; ``main``, ``#version``, ``#extension``, ``#line``,
``#pragma``, ``#include``, ``layout``, storage buffers, images, samplers, textures, shader inputs
and outputs, ``gl_*`` names and uniforms the scene does not pin are refused, naming the file and
line.  Every identifier of the file's own is renamed (``u<k>_name``), so that two files, a
raymarcher and sdfbench's ``sdfb_`` names never clash; pinned uniforms become constants.

The float64 rewrite (`UserGLSL.double_source`): types to their double forms, floating literals
suffixed ``lf`` (a literal without it is a float: 2.4e-8 off where ``lf`` gives 2.2e-16), and the
built-ins GLSL has no double form of (sin, cos, exp, log, pow, atan, ...) to the prelude's
(``double.glsl``); the few that have none there (bit casts, asinh, derivatives) are refused by
name.  `evaluate_double` runs it on GL: the truth of a ``glsl`` node is never float32.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import InputError

# -- tokens -----------------------------------------------------------------------------------------
_TOKEN = re.compile(
    r"""
    (?P<nl>\n)
  | (?P<ws>[ \t\r\f\v]+)
  | (?P<cline>//[^\n]*)
  | (?P<cblock>/\*.*?\*/)
  | (?P<copen>/\*)
  | (?P<num>(?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?(?:lf|LF|f|F)?
          | \d+[eE][+-]?\d+(?:lf|LF|f|F)?
          | 0[xX][0-9a-fA-F]+[uU]?
          | \d+[uU]?)
  | (?P<ident>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op><<=|>>=|\+\+|--|<<|>>|<=|>=|==|!=|&&|\|\||\^\^|\+=|-=|\*=|/=|%=|&=|\|=|\^=|[-+*/%<>=!~&|^?:;,.(){}\[\]#\\])
  | (?P<bad>.)
    """,
    re.VERBOSE | re.DOTALL,
)


@dataclass(frozen=True)
class Token:
    kind: str  # nl, ws, cline, cblock, num, ident, op
    text: str
    line: int  # 1-based


def tokenize(text: str, path: str = "<glsl>") -> list[Token]:
    """The tokens of `text`, each with its line; `InputError` at a character GLSL has not (with
    its line) or a comment that never ends."""
    out, line = [], 1
    for m in _TOKEN.finditer(text):
        kind, s = m.lastgroup, m.group()
        if kind == "bad":
            raise InputError(path, f"line {line}", f"{s!r} is not a GLSL character")
        if kind == "copen":
            raise InputError(path, f"line {line}", "a /* comment that is never closed")
        out.append(Token(kind, s, line))
        line += s.count("\n")
    return out


# -- what GLSL itself names (never renamed) --------------------------------------------------------
KEYWORDS = frozenset(
    """
attribute const uniform varying buffer shared coherent volatile restrict readonly writeonly
atomic_uint layout centroid flat smooth noperspective patch sample break continue do for while
switch case default if else subroutine in out inout float double int void bool true false
invariant precise discard return mat2 mat3 mat4 dmat2 dmat3 dmat4 mat2x2 mat2x3 mat2x4 mat3x2
mat3x3 mat3x4 mat4x2 mat4x3 mat4x4 dmat2x2 dmat2x3 dmat2x4 dmat3x2 dmat3x3 dmat3x4 dmat4x2
dmat4x3 dmat4x4 vec2 vec3 vec4 ivec2 ivec3 ivec4 bvec2 bvec3 bvec4 dvec2 dvec3 dvec4 uint uvec2
uvec3 uvec4 lowp mediump highp precision struct defined
""".split()
)
BUILTINS = frozenset(
    """
radians degrees sin cos tan asin acos atan sinh cosh tanh asinh acosh atanh pow exp log exp2
log2 sqrt inversesqrt abs sign floor trunc round roundEven ceil fract mod modf min max clamp mix
step smoothstep isnan isinf floatBitsToInt floatBitsToUint intBitsToFloat uintBitsToFloat fma
frexp ldexp packUnorm2x16 packSnorm2x16 packUnorm4x8 packSnorm4x8 unpackUnorm2x16
unpackSnorm2x16 unpackUnorm4x8 unpackSnorm4x8 packHalf2x16 unpackHalf2x16 packDouble2x32
unpackDouble2x32 length distance dot cross normalize faceforward reflect refract matrixCompMult
outerProduct transpose determinant inverse lessThan lessThanEqual greaterThan greaterThanEqual
equal notEqual any all not uaddCarry usubBorrow umulExtended imulExtended bitfieldExtract
bitfieldInsert bitfieldReverse bitCount findLSB findMSB dFdx dFdy fwidth dFdxFine dFdyFine
dFdxCoarse dFdyCoarse fwidthFine fwidthCoarse interpolateAtCentroid interpolateAtSample
interpolateAtOffset noise1 noise2 noise3 noise4 __LINE__ __FILE__ __VERSION__ GL_core_profile
GL_ES
""".split()
)
# refused wherever they appear, with what they are
REFUSED_WORDS = {
    "main": "defines main (sdfbench writes the shader's main; a file holds functions and constants)",
    "layout": "uses layout (bindings are sdfbench's)",
    "buffer": "declares a storage buffer",
    "shared": "declares shared memory",
    "attribute": "declares a shader input",
    "varying": "declares a shader input or output",
    "discard": "uses discard (a fragment shader's)",
    "barrier": "uses barrier (a compute shader's)",
    "subroutine": "declares a subroutine",
    "atomic_uint": "declares an atomic counter",
}
_REFUSED_PREFIXES = (
    ("gl_", "uses a gl_ variable (a shader's built-in inputs and outputs)"),
    ("sampler", "declares a sampler"),
    ("isampler", "declares a sampler"),
    ("usampler", "declares a sampler"),
    ("image", "declares an image"),
    ("iimage", "declares an image"),
    ("uimage", "declares an image"),
    ("texture", "reads a texture"),
    ("texel", "reads a texture"),
    ("imageLoad", "reads an image"),
    ("atomic", "uses atomic operations"),
    ("memoryBarrier", "uses a memory barrier"),
)
ALLOWED_DIRECTIVES = ("define", "undef", "if", "ifdef", "ifndef", "elif", "else", "endif")
# built-ins without a double form: the double rewrite calls the prelude's (double.glsl)
DOUBLE_PRELUDE = (
    "sin",
    "cos",
    "tan",
    "asin",
    "acos",
    "atan",
    "sinh",
    "cosh",
    "tanh",
    "exp",
    "exp2",
    "log",
    "log2",
    "pow",
    "radians",
    "degrees",
)
NO_DOUBLE = {
    name: f"{name}() has no double form in GLSL or in sdfbench's prelude"
    for name in (
        "asinh",
        "acosh",
        "atanh",
        "floatBitsToInt",
        "floatBitsToUint",
        "intBitsToFloat",
        "uintBitsToFloat",
        "packHalf2x16",
        "unpackHalf2x16",
        "packUnorm2x16",
        "packSnorm2x16",
        "unpackUnorm2x16",
        "unpackSnorm2x16",
        "packUnorm4x8",
        "packSnorm4x8",
        "unpackUnorm4x8",
        "unpackSnorm4x8",
        "noise1",
        "noise2",
        "noise3",
        "noise4",
        "dFdx",
        "dFdy",
        "fwidth",
    )
}
DOUBLE_TYPES = {
    "float": "double",
    "vec2": "dvec2",
    "vec3": "dvec3",
    "vec4": "dvec4",
    **{
        f"mat{s}": f"dmat{s}"
        for s in ("2", "3", "4", "2x2", "2x3", "2x4", "3x2", "3x3", "3x4", "4x2", "4x3", "4x4")
    },
}
UNIFORM_TYPES = {
    "float": 1,
    "int": 1,
    "vec2": 2,
    "vec3": 3,
    "vec4": 4,
    "ivec2": 2,
    "ivec3": 3,
    "ivec4": 4,
}
MAP_TYPES = {"float": "", "vec2": ".x", "vec4": ".x"}  # map's return type -> its distance


def _refused(word: str) -> str | None:
    if word in REFUSED_WORDS:
        return REFUSED_WORDS[word]
    for prefix, why in _REFUSED_PREFIXES:
        if word.startswith(prefix) and word not in BUILTINS:
            return why
    return None


def renamed(name: str, prefix: str) -> str:
    """A user identifier under the file's prefix (one to one: names that start with ``_`` take
    ``<prefix>x``, the others ``<prefix>_``, so no two names meet and none holds ``__``)."""
    return f"{prefix}x{name}" if name.startswith("_") else f"{prefix}_{name}"


@dataclass(frozen=True)
class Uniform:
    type: str
    name: str
    value: tuple


class UserGLSL:
    """One user file, checked and renamed.

    Parameters
    ----------
    text : str
        The file's text.
    path : str
        For messages (``FILE:LINE``).
    prefix : str
        Of the file's identifiers (``u1``, ``u2``, ...).
    entry : str
        The function it must define: ``map`` (float, vec2 or vec4 of a vec3) or ``trace``.
    uniforms : dict
        The scene's pins: name -> number or list of numbers.
    key : str
        The scene key the pins came from, for messages.
    outside : dict
        Names the file uses but does not define, mapped to sdfbench's (a raymarcher's ``map``).
    """

    def __init__(
        self,
        text: str,
        path: str,
        prefix: str,
        entry: str,
        uniforms: dict | None = None,
        key: str = "",
        outside: dict | None = None,
    ):
        self.path, self.prefix, self.entry = path, prefix, entry
        self.tokens = tokenize(text, path)
        self.outside = outside or {}
        self.uniforms = self._check(uniforms or {}, key)
        self.entry_type = self._entry_type()
        for name in self.outside:  # what sdfbench gives the file, the file may not define
            if self._defines(name):
                self._fail(
                    self._defines(name),
                    f"defines {name}: the scene's {name} is in scope "
                    "(a raymarcher calls it; it does not define it)",
                )

    # -- checks --------------------------------------------------------------------------------
    def _fail(self, line: int, what: str):
        raise InputError(self.path, f"line {line}", what)

    def _code(self) -> list[Token]:
        return [t for t in self.tokens if t.kind not in ("ws", "nl", "cline", "cblock")]

    def _check(self, pins: dict, key: str) -> dict:
        depth, out = 0, {}
        code = self._code()
        at_line_start = True
        for i, t in enumerate(self.tokens):
            if t.kind == "op" and t.text == "#" and at_line_start:
                words = [u for u in self.tokens[i + 1 : i + 4] if u.kind == "ident"]
                d = words[0].text if words else ""
                if d not in ALLOWED_DIRECTIVES:
                    self._fail(
                        t.line,
                        f"#{d} is refused (a file may use #{', #'.join(ALLOWED_DIRECTIVES)})",
                    )
            if t.kind == "nl":
                at_line_start = True
            elif t.kind not in ("ws",):
                at_line_start = False
        for i, t in enumerate(code):
            if t.kind == "op":
                depth += {"{": 1, "}": -1}.get(t.text, 0)
            if t.kind != "ident":
                continue
            if i > 0 and code[i - 1].text == ".":  # a swizzle or a member: not a name
                continue
            why = _refused(t.text)
            if why:
                self._fail(t.line, f"{t.text}: {why}")
            if t.text in ("in", "out", "inout") and depth == 0 and not self._in_parens(code, i):
                self._fail(
                    t.line,
                    f"{t.text}: declares a shader {t.text}put (a file holds "
                    "functions and constants)",
                )
            if t.text == "uniform":
                u = self._uniform(code, i, pins, key)
                out[u.name] = u
        for name in pins:
            if name not in out:
                raise InputError(key or self.path, name, f"{self.path} declares no uniform {name}")
        return out

    @staticmethod
    def _in_parens(code: list[Token], i: int) -> bool:
        depth = 0
        for t in code[:i]:
            depth += {"(": 1, ")": -1}.get(t.text, 0) if t.kind == "op" else 0
        return depth > 0

    def _uniform(self, code, i, pins, key) -> Uniform:
        parts = code[i + 1 : i + 4]
        if (
            len(parts) < 3
            or parts[0].kind != "ident"
            or parts[1].kind != "ident"
            or parts[2].text != ";"
        ):
            self._fail(code[i].line, "uniform: declare one uniform a line, as uniform TYPE NAME;")
        typ, name = parts[0].text, parts[1].text
        if typ not in UNIFORM_TYPES:
            self._fail(
                code[i].line,
                f"uniform {typ} {name}: a pinned uniform is one of {', '.join(UNIFORM_TYPES)}",
            )
        if name not in pins:
            self._fail(
                code[i].line,
                f"uniform {name} is not pinned: give the scene's node "
                f"uniforms = {{ {name} = ... }} (a map is traced as one frame)",
            )
        v = pins[name]
        n = UNIFORM_TYPES[typ]
        vals = tuple(v) if isinstance(v, (list, tuple)) else (v,)
        if len(vals) != n or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in vals
        ):
            raise InputError(
                key or self.path,
                name,
                f"uniform {typ} {name} takes {n} finite number{'s' if n > 1 else ''}, got {v!r}",
            )
        if typ.startswith(("int", "ivec")) and not all(float(x).is_integer() for x in vals):
            raise InputError(
                key or self.path, name, f"uniform {typ} {name} takes whole numbers, got {v!r}"
            )
        return Uniform(typ, name, vals)

    def _defines(self, name: str) -> int:
        """The line where the file defines a function `name` (0: it does not)."""
        code = self._code()
        for i in range(1, len(code) - 1):
            if (
                code[i].text == name
                and code[i + 1].text == "("
                and code[i - 1].kind == "ident"
                and code[i - 1].text != "return"
                and not self._in_parens(code, i)
            ):
                return code[i].line
        return 0

    def _entry_type(self) -> str:
        code = self._code()
        for i in range(1, len(code) - 1):
            if (
                code[i].text == self.entry
                and code[i + 1].text == "("
                and code[i - 1].kind == "ident"
            ):
                if self._in_parens(code, i) or code[i - 1].text in ("return",):
                    continue
                typ = code[i - 1].text
                if self.entry == "map" and typ not in MAP_TYPES:
                    self._fail(
                        code[i].line,
                        f"map returns {typ}: it returns float (the distance), "
                        "or vec2 or vec4 whose .x is the distance",
                    )
                return typ
        want = (
            "float map(vec3 p)"
            if self.entry == "map"
            else "bool trace(vec3 ro, vec3 rd, float tmin, float tmax, out float t, out vec3 n, out int steps)"
        )
        raise InputError(
            self.path, "", f"defines no {self.entry}: a file of this kind defines {want}"
        )

    # -- the texts -----------------------------------------------------------------------------
    @property
    def entry_name(self) -> str:
        return renamed(self.entry, self.prefix)

    def _members(self) -> set[int]:
        """Token indices of struct members' names (``struct S { float a, b; }``: a and b), which
        keep their names as the accesses after a dot do."""
        code = [
            (i, t)
            for i, t in enumerate(self.tokens)
            if t.kind not in ("ws", "nl", "cline", "cblock")
        ]
        out, depth, first, brackets = set(), 0, True, 0
        for k, (i, t) in enumerate(code):
            if depth == 0:
                if (
                    t.text == "{"
                    and k > 0
                    and (
                        code[k - 1][1].text == "struct"
                        or (k > 1 and code[k - 2][1].text == "struct")
                    )
                ):
                    depth, first = 1, True
                continue
            if t.text == "{":
                depth += 1
            elif t.text == "}":
                depth -= 1
            elif t.text == "[":
                brackets += 1
            elif t.text == "]":
                brackets -= 1
            elif t.text == ";":
                first = True
            elif (
                t.kind == "ident"
                and brackets == 0
                and t.text not in ("const", "highp", "mediump", "lowp")
            ):
                if first:
                    first = False  # the declaration's type
                else:
                    out.add(i)
        return out

    def _text(self, double: bool) -> str:
        out = []
        members = self._members()
        skip = False  # inside a dropped statement (double: precision ...;)
        for i, t in enumerate(self.tokens):
            if skip:
                skip = t.text != ";"
                out.append("\n" * t.text.count("\n"))
                continue
            s = t.text
            if t.kind in ("cline", "cblock"):
                s = "\n" * t.text.count("\n") or " "  # comments go, their lines stay
            elif t.kind == "num" and double and self._is_float(s):
                s = s.rstrip("fF").rstrip("lL") + "lf"
            elif t.kind == "ident":
                prev = self._prev_code(i)
                if (prev is not None and prev.text == ".") or i in members:
                    pass  # a swizzle or a member
                elif prev is not None and prev.text == "#" and s in ALLOWED_DIRECTIVES:
                    pass  # a directive's name
                elif s == "uniform":
                    s = "const"  # pinned: its value follows its name (below)
                elif s in self.outside:
                    s = self.outside[s]
                elif double and s in ("highp", "mediump", "lowp"):
                    s = ""
                elif double and s == "precision":
                    skip, s = True, ""
                elif double and s in DOUBLE_TYPES:
                    s = DOUBLE_TYPES[s]
                elif double and s in NO_DOUBLE:
                    self._fail(
                        t.line,
                        f"{s}: {NO_DOUBLE[s]}, so the truth cannot be computed in "
                        "float64 (write it with other functions)",
                    )
                elif double and s in DOUBLE_PRELUDE and self._next_code(i) == "(":
                    s = f"sdfb_d{s}"
                elif s not in KEYWORDS and s not in BUILTINS:
                    s = renamed(s, self.prefix)
            out.append(s)
        text = "".join(out)
        for u in self.uniforms.values():  # the pinned values after each declaration
            typ = DOUBLE_TYPES.get(u.type, u.type) if double else u.type
            vals = ", ".join(self._literal(v, u.type, double) for v in u.value)
            name = renamed(u.name, self.prefix)
            text = re.sub(
                rf"\bconst\s+{typ}\s+{name}\s*;", f"const {typ} {name} = {typ}({vals});", text
            )
        return text

    @staticmethod
    def _literal(v, typ: str, double: bool) -> str:
        if typ.startswith(("int", "ivec")):
            return str(int(v))
        s = repr(float(v))
        s = s if ("e" in s or "." in s) else s + ".0"
        return s + ("lf" if double else "")

    @staticmethod
    def _is_float(s: str) -> bool:
        return not s.lower().startswith("0x") and ("." in s or "e" in s.lower() or s[-1] in "fF")

    def _prev_code(self, i: int) -> Token | None:
        for t in reversed(self.tokens[:i]):
            if t.kind not in ("ws", "nl", "cline", "cblock"):
                return t
        return None

    def _next_code(self, i: int) -> str | None:
        for t in self.tokens[i + 1 :]:
            if t.kind not in ("ws", "nl", "cline", "cblock"):
                return t.text
        return None

    @cached_property
    def float_source(self) -> str:
        """The file renamed, its uniforms pinned as constants, lines where they were."""
        return self._text(double=False)

    @cached_property
    def double_source(self) -> str:
        """The float64 rewrite of `float_source` (module docstring)."""
        return self._text(double=True)

    def distance_call(self, arg: str) -> str:
        """GLSL calling the map on `arg` (a vec3 or dvec3) and taking its distance."""
        return f"{self.entry_name}({arg}){MAP_TYPES.get(self.entry_type, '')}"


# -- the float64 evaluation (the truth of a glsl node) ---------------------------------------------
EVAL_ROW = 1024  # points a row of the evaluation's item grid
USER_LINE = 100_001  # the user's text starts at this line of the program (`#line`)


def _double_program(user: UserGLSL) -> str:
    from .. import gl, paths

    return "\n".join(
        [
            "#version 450",
            f"layout(local_size_x = {gl.LOCAL[0]}, local_size_y = {gl.LOCAL[1]}) in;",
            "uniform int sdfb_row0, sdfb_rows, sdfb_nx;",
            "layout(std430, binding = 2) readonly buffer sdfb_In { double sdfb_pts[]; };",
            "layout(std430, binding = 4) writeonly buffer sdfb_Out { double sdfb_f[]; };",
            paths.package_text("sdfbench.scene", "double.glsl"),
            f"#line {USER_LINE}",
            user.double_source,
            "#line 200001",
            "void main() {",
            "    const int x = int(gl_GlobalInvocationID.x), yl = int(gl_GlobalInvocationID.y);",
            "    if (x >= sdfb_nx || yl >= sdfb_rows) return;",
            "    const int i = yl * sdfb_nx + x;",
            "    const dvec3 p = dvec3(sdfb_pts[3 * i], sdfb_pts[3 * i + 1], sdfb_pts[3 * i + 2]);",
            f"    sdfb_f[i] = double({user.distance_call('p')});",
            "}",
        ]
    )


def user_errors(user: UserGLSL, log: str, first_line: int, what: str = "") -> InputError:
    """The compiler's log as one `InputError`: a line ``FILE:LINE: message`` per error in the
    user's text (its lines start at `first_line` of the program), or the log itself."""
    lines = []
    for m in re.finditer(r"\d+[:(](\d+)\)?(?:\(\d+\))?\s*:\s*(error[^\n]*)", log):
        line = int(m.group(1)) - first_line + 1
        if line >= 1:
            lines.append(f"{user.path}:{line}: {m.group(2).strip()}")
    body = "; ".join(lines) if lines else log.strip().splitlines()[-1]
    return InputError(user.path, "", f"does not compile{what}: {body}")


def evaluate_double(user: UserGLSL, points: np.ndarray, timeout: float | None = None) -> np.ndarray:
    """The map's distance at `points` (..., 3) in float64, on GL: its float64 rewrite with the
    double prelude.  `InputError` (the user's FILE:LINE) where the rewrite does not compile;
    `sdfbench.gl.GLTimeout` where it runs past `timeout` seconds."""
    from .. import gl
    from ..errors import DeviceError
    from ..system import status

    st = status("gl")
    if not st.present:
        raise DeviceError(f"a glsl node's truth is computed on GL: {st.line()}")
    p = np.asarray(points, np.float64)
    shape = p.shape[:-1]
    pts = p.reshape(-1, 3)
    n = len(pts)
    if n == 0:
        return np.zeros(shape)
    nx = min(n, EVAL_ROW)
    ny = -(-n // nx)
    rows = np.zeros((ny * nx, 3))
    rows[:n] = pts
    prog = gl.Program(
        f"{user.path} in float64",
        _double_program(user),
        (nx, ny),
        row_buffers={2: rows.reshape(ny, nx, 3)},
        uniforms={"sdfb_nx": nx},
        outputs={"f": gl.Output(4, "f8")},
    )
    w = gl.worker()
    limit = timeout or gl.user_timeout()
    try:
        h = w.prepare(prog, timeout=limit)
    except gl.GLCompileError as e:
        raise user_errors(user, e.log, USER_LINE, " in its float64 rewrite") from None
    try:
        r = w.run(h, timeout=limit, name=f"{user.path} (float64)")
    finally:
        w.release(h)
    return r.outputs["f"].ravel()[:n].reshape(shape)
