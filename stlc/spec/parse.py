"""Spec text → AST.  The only module that imports lark.

The grammar ships as package data (``grammar/stl.lark``).  The parser is LALR(1) with lark's
contextual lexer, so statement keywords (``model``, ``spec``, ``delta`` ...) stay usable as names
inside expressions; only the formula words (:data:`RESERVED_WORDS`: ``G F U O H S X always
eventually until once historically since next prev rise fall and or xor not implies iff true
false``) are reserved.

Lark's parse trees are converted to :mod:`stlc.spec.ast` with an explicit stack, so a formula
nested thousands deep never reaches the recursion limit.  Syntax errors become
:class:`~stlc.errors.SpecError` with a span and a hint; the hints come from a table of bad
examples (:data:`SYNTAX_EXAMPLES`) matched against the parser state, the way lark's
``match_examples`` intends, with a few generic fall-backs.
"""

from __future__ import annotations

import math
from functools import lru_cache

from lark import Lark, Token, Tree
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from .. import _resources
from ..errors import Span, SpecError
from .ast import File, Node, Stmt

#: the formula words of the grammar, which cannot be used as names
RESERVED_WORDS = ("G", "F", "U", "O", "H", "S", "X", "always", "eventually", "until", "once",
                  "historically", "since", "next", "prev", "rise", "fall", "and", "or", "xor", "not",
                  "implies", "iff", "true", "false")

STATEMENT_WORDS = ("model", "let", "predicate", "alpha", "domain", "initial", "assume", "require",
                   "region", "spec")

#: label → bad examples; a syntax error whose parser state matches an example gets the label as hint.
SYNTAX_EXAMPLES: dict[str, list[str]] = {
    "to compare two values use >=, >, <=, <, == or != (a single = is not a comparison)": [
        "predicate p = x = 1", "spec = G[0,1] (x = 1)",
    ],
    "a temporal operator takes its interval in square brackets, e.g. G[0, 2] p, or none "
    "(G p: to the end of the trace)": [
        "spec = G p[0, 1]", "spec = G 0, 1] p",
    ],
    "rise and fall take their operand in parentheses: rise(p), fall(x > 0)": [
        "spec = rise p", "spec = fall p", "spec = rise",
    ],
    "an interval is written [a, b] with two numbers": [
        "spec = G[0] p", "spec = G[0,] p", "spec = F[,2] p", "spec = G[0 2] p", "domain x in [1]",
        "spec = G[0,1,2] p",
    ],
    "each line holds one statement that starts with one of: " + ", ".join(STATEMENT_WORDS): [
        "foo x", "x >= 0", "mu1 = x >= 0", "formula = G[0,1] p", "predicates p = x >= 0",
    ],
    "a statement is missing its '=': write e.g. `spec = G[0,2] p` or `predicate p = x >= 0`": [
        "spec G[0,1] p", "predicate p x >= 0", "let r norm(x)", "alpha p 10*h",
    ],
    "the expression ends too early: an operand is missing after the operator": [
        "spec = p &", "spec = p |", "spec = p ->", "predicate p = x + >= 0", "predicate p = x >= ",
        "spec = !", "predicate p = x * >= 0", "let r = 1 +",
    ],
    "two operands in a row: is an operator (&, |, ->, U[a,b], +, *) missing between them?": [
        "spec = p q", "predicate p = x y >= 0", "spec = G[0,1] p q", "let r = 2 x",
    ],
    "a '(' is not closed on this line": [
        "spec = (p & q", "predicate p = (x + 1 >= 0", "let r = norm(x, v",
    ],
    "a ')' has no matching '('": [
        "spec = p & q)", "predicate p = x + 1) >= 0",
    ],
    "`model` takes a model name or a path to a YAML file, e.g. `model segway` or "
    "`model ./pendulum.yaml`": ["model", "model segway extra", "model ./p.yaml x"],
    "write `assume lipschitz L` or `assume invariant`": ["assume", "assume lipschitz", "assume foo"],
    "write `require delta >= X`": ["require", "require delta", "require delta > 1", "require x >= 1"],
    "write `domain NAME in [lo, hi]`": ["domain x", "domain x [0, 1]", "domain x in"],
}


_CHAR_HINTS = {
    '"': "strings are not part of the spec language; names and numbers are written bare",
    "'": "strings are not part of the spec language; names and numbers are written bare",
    "~": "negation is written ! or not",
    "\\": "a statement must fit on one line",
    ";": "one statement per line; there is no ';'",
}


@lru_cache(maxsize=1)
def _examples() -> dict[str, list[str]]:
    """The example table, each example also as a complete line (errors usually hit the newline)."""
    return {label: [e for ex in exs for e in (ex, ex + "\n")] for label, exs in SYNTAX_EXAMPLES.items()}


@lru_cache(maxsize=1)
def _lark() -> Lark:
    """One LALR parser of the grammar with both start symbols (building it is most of the
    cost of a parse, so it is built once for files and expressions)."""
    grammar = _resources.read_text("grammar", "stl.lark")
    return Lark(grammar, parser="lalr", lexer="contextual", propagate_positions=True,
                maybe_placeholders=False, start=["start", "expr"])


class _From:
    """The parser seen from one start symbol: ``parse(text)`` starts there (the error
    matching re-parses through it); everything else is the parser's."""

    def __init__(self, lark: Lark, start: str):
        self._lark, self._start = lark, start

    def parse(self, text: str):
        return self._lark.parse(text, start=self._start)

    def __getattr__(self, name: str):
        return getattr(self._lark, name)


@lru_cache(maxsize=1)
def _parser() -> _From:
    return _From(_lark(), "start")


@lru_cache(maxsize=1)
def _expr_parser() -> _From:
    return _From(_lark(), "expr")


def _span(meta_or_tok, source: str, text: str, line0: int = 0, col0: int = 0) -> Span | None:
    line = getattr(meta_or_tok, "line", None)
    if line is None:
        return None
    end_line = getattr(meta_or_tok, "end_line", None)
    end_col = getattr(meta_or_tok, "end_column", None)
    col = meta_or_tok.column
    # col0 shifts only positions on the first line (an expression embedded in a larger text)
    return Span(line + line0, col + (col0 if line == 1 else 0),
                None if end_line is None else end_line + line0,
                None if end_col is None else end_col + (col0 if end_line == 1 else 0),
                source, text)


def _convert(tree, source: str, text: str, line0: int = 0, col0: int = 0) -> Node:
    """Lark tree → ast.Node, post-order with an explicit stack."""
    out: dict[int, Node] = {}
    stack: list[tuple[object, bool]] = [(tree, False)]
    while stack:
        node, done = stack.pop()
        if isinstance(node, Token):
            continue
        if not done:
            stack.append((node, True))
            for ch in node.children:
                if isinstance(ch, Tree):
                    stack.append((ch, False))
            continue
        kind = str(node.data)
        span = _span(node.meta, source, text, line0, col0) if not node.meta.empty else None
        value = None
        kids: list[Node] = []
        for ch in node.children:
            if isinstance(ch, Token):
                if value is None:
                    value = str(ch)
                    if span is None:
                        span = _span(ch, source, text, line0, col0)
            else:
                kids.append(out.pop(id(ch)))
        out[id(node)] = Node(kind, tuple(kids), value, span)
    return out[id(tree)]


def _terminal_text(parser: Lark, name: str) -> str:
    if name == "$END":
        return "end of input"
    if name == "_NL":
        return "end of line"
    if name == "NAME":
        return "a name"
    if name == "NUMBER":
        return "a number"
    try:
        pat = parser.get_terminal(name).pattern
    except KeyError:
        return name
    if pat.type == "str":
        return repr(pat.value)
    return name


def _syntax_error(err: UnexpectedInput, parser: Lark, source: str, text: str,
                  line0: int = 0, col0: int = 0) -> SpecError:
    line = getattr(err, "line", None) or 1
    col = getattr(err, "column", None) or 1
    if isinstance(err, UnexpectedToken) and err.token.type in ("$END",):
        lines = text.splitlines() or [""]
        line, col = len(lines), len(lines[-1]) + 1
    if not isinstance(line, int) or line < 1:
        line, col = 1, 1
    if isinstance(err, UnexpectedCharacters):
        ch = text[err.pos_in_stream] if 0 <= err.pos_in_stream < len(text) else "?"
        message = f"unexpected character {ch!r}"
        width = 1
    elif isinstance(err, UnexpectedToken):
        tok = err.token
        if tok.type == "_NL":
            message = "unexpected end of line"
        elif tok.type == "$END":
            message = "unexpected end of input"
        else:
            message = f"unexpected {tok.value!r}"
        width = max(1, len(str(tok.value))) if tok.type not in ("_NL", "$END") else 1
    else:
        message = "unexpected end of input"
        width = 1
    hint = None
    if isinstance(err, UnexpectedCharacters):
        hint = _CHAR_HINTS.get(ch, "this character is not part of the spec language; allowed are "
                               "letters, digits, _ ( ) [ ] , . + - * / ^ < > = ! & | and # comments")
    else:
        hint = _example_hint(err, parser, text, line)
    if hint is None:
        expected = sorted(getattr(err, "expected", None) or getattr(err, "allowed", None) or [])
        shown = [_terminal_text(parser, e) for e in expected if not e.startswith("__")]
        if shown:
            hint = "expected " + ", ".join(shown[:12]) + (" ..." if len(shown) > 12 else "")
    col_adj = col + (col0 if line == 1 else 0)
    span = Span(line + line0, col_adj, line + line0, col_adj + width, source, None)
    return SpecError(message, span=span, hint=hint)


def _example_hint(err: UnexpectedInput, parser: Lark, text: str, line: int) -> str | None:
    """Match the error against the example table.

    Lark compares parser states including the depth of the stack, which grows with every earlier
    statement, so the offending line is re-parsed on its own and that error is matched.
    """
    lines = text.splitlines()
    candidates = [err]
    if 1 <= line <= len(lines):
        try:
            parser.parse(lines[line - 1] + "\n")
        except UnexpectedInput as alone:
            candidates.insert(0, alone)
        except Exception:
            pass
    for cand in candidates:
        try:
            label = cand.match_examples(parser.parse, _examples(), use_accepts=True)
        except Exception:  # the example table is advisory; never let it mask the real error
            label = None
        if label:
            return label
    return None


def parse_file(text: str, source: str = "<string>") -> File:
    """Parse a whole spec file into an :class:`~stlc.spec.ast.File` (no name resolution yet)."""
    parser = _parser()
    try:
        tree = parser.parse(text)
    except UnexpectedInput as err:
        e = _syntax_error(err, parser, source, text)
        raise SpecError(e.message, span=e.span.with_source(source, text), hint=e.hint) from None
    statements: list[Stmt] = []
    for st in tree.children:
        if not isinstance(st, Tree):
            continue
        kind = str(st.data)
        name = None
        name_span = None
        body: list[Node] = []
        for ch in st.children:
            if isinstance(ch, Token):
                if name is None:
                    name = str(ch)
                    name_span = _span(ch, source, text)
            else:
                body.append(_convert(ch, source, text))
        span = _span(st.meta, source, text) if not st.meta.empty else None
        statements.append(Stmt(kind, name, tuple(body), span, name_span))
    return File(tuple(statements), source, text)


def parse_expression_ast(text: str, *, source: str = "<string>", line: int = 1,
                         column: int = 1) -> Node:
    """Parse one expression (arithmetic or formula).  ``line``/``column`` say where ``text``
    starts in its enclosing file, so spans point into that file."""
    parser = _expr_parser()
    if "\n" in text:
        text = text.replace("\r\n", " ").replace("\n", " ")
    try:
        tree = parser.parse(text)
    except UnexpectedInput as err:
        e = _syntax_error(err, parser, source, text, line - 1, column - 1)
        raise SpecError(e.message, span=e.span.with_source(source, None), hint=e.hint) from None
    if isinstance(tree, Token):  # a bare NAME or NUMBER is inlined by `?` rules
        kind = "number" if tree.type == "NUMBER" else "name"
        return Node(kind, (), str(tree), _span(tree, source, None, line - 1, column - 1))
    return _convert(tree, source, None, line - 1, column - 1)


def number_value(text: str, span: Span | None) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise SpecError(f"number {text} is too large to represent", span=span,
                        hint="numbers must be finite double-precision values")
    return value
