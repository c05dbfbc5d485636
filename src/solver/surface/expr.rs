//! A small, safe expression language for user-defined surfaces, and the two
//! surfaces built from it: graphs z = f(u, v) ([`ExplicitSurface`]) and general
//! maps x(u, v) = (x, y, z) ([`ParametricSurface`]).
//!
//! Nothing is ever executed: an expression is parsed into a flat, constant-folded
//! program of arithmetic operations on `u` and `v` and evaluated over any
//! [`Scalar`], so evaluating it over hyper-dual numbers gives exact first and
//! second derivatives, just as for the built-in surfaces.
//!
//! # Grammar
//!
//! ```text
//! expr   := term   (("+" | "-") term)*          left-associative
//! term   := unary  (("*" | "/") unary)*         left-associative
//! unary  := ("-" | "+") unary | power
//! power  := atom ("^" unary)?                   right-associative
//! atom   := number | name | name "(" args ")" | "(" expr ")"
//! args   := expr ("," expr)*
//! number := digits ["." [digits]] [exponent] | "." digits [exponent]
//! exponent := ("e" | "E") ["+" | "-"] digits
//! ```
//!
//! * `^` binds tighter than unary minus and is right-associative:
//!   `-u^2` is `-(u^2)`, `2^3^2` is `2^9`, and `2^-1` is allowed.
//! * Names: the variables `u`, `v` and their aliases `x` (= `u`) and `y` (= `v`);
//!   the constants `pi` and `e`; the functions `sin cos tan asin acos atan
//!   sinh cosh tanh exp ln log sqrt abs` (one argument) and
//!   `atan2(a, b) pow(a, b) min(a, b) max(a, b)` (two arguments).
//!   `log` is the natural logarithm, the same as `ln`. Names are case-sensitive;
//!   there are no other names, no assignments and no implicit multiplication
//!   (`2u` is an error, write `2*u`). Whitespace is allowed anywhere between tokens.
//! * Numbers: `123`, `1.5`, `.5`, `1.`, `1e-3`, `2.5E+4`; a number must be finite.
//!
//! # Semantics
//!
//! * `a^b` and `pow(a, b)`: if the exponent is a constant integer (after constant
//!   folding), the result is exact at negative bases (`(-2)^3 = -8`): `powi`
//!   up to [`MAX_POWI`] in magnitude, the real power of an integer beyond; another
//!   constant exponent uses a real power (NaN for a negative base); a variable
//!   exponent is `exp(b ln a)`, defined for `a > 0` only.
//! * `atan2(a, b)` is the angle of the point (b, a), as in C: `atan2(y, x)`.
//! * `abs`, `min` and `max` choose on the real part and return the chosen
//!   branch with its derivatives; `min`/`max` propagate a NaN argument instead of
//!   hiding it, so that an undefined branch is still reported.
//! * Sub-expressions without `u` or `v` are evaluated once, at parse time.
//!
//! # Limits
//!
//! Input is bounded so that hostile strings cannot exhaust memory or the stack:
//! at most [`MAX_EXPRESSION_LEN`] characters (checked before parsing) and at most
//! [`MAX_NESTING_DEPTH`] levels of nesting, counting parentheses, function
//! calls, unary signs and powers (`2^2^2` nests twice). Evaluation is iterative.

use std::f64::consts::{E, PI};
use std::fmt;

use super::{
    Domain, Jet, ParametricMap, Scalar, Surface, SurfaceError, SurfaceInfo, check_regular, jet_of,
};

/// The longest accepted expression, in characters.
pub const MAX_EXPRESSION_LEN: usize = 4096;
/// The deepest accepted nesting of parentheses, function calls, unary signs and powers.
pub const MAX_NESTING_DEPTH: usize = 64;

/// Side of the sample grid the surface constructors check the surface on.
const CHECK_GRID: usize = 17;

/// A syntax error in an expression.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{message} at position {position}")]
pub struct ExprError {
    pub message: String,
    /// 1-based character (not byte) position of the fault; one past the last
    /// character for an unexpected end.
    pub position: usize,
}

impl ExprError {
    fn new(message: impl Into<String>, position: usize) -> Self {
        Self {
            message: message.into(),
            position,
        }
    }

    /// The error as a [`SurfaceError::Expression`] of the named field (`f`, `x`, `y`, `z`).
    pub fn in_field(self, field: &str) -> SurfaceError {
        SurfaceError::Expression {
            field: field.to_string(),
            message: self.message,
            position: self.position,
        }
    }
}

/// One-argument functions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Func1 {
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Exp,
    Ln,
    Sqrt,
    Abs,
}

/// Two-argument functions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Func2 {
    Atan2,
    Pow,
    Min,
    Max,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Func {
    One(Func1),
    Two(Func2),
}

/// Every function name, in the order error messages list them.
const FUNCTIONS: [(&str, Func); 18] = [
    ("sin", Func::One(Func1::Sin)),
    ("cos", Func::One(Func1::Cos)),
    ("tan", Func::One(Func1::Tan)),
    ("asin", Func::One(Func1::Asin)),
    ("acos", Func::One(Func1::Acos)),
    ("atan", Func::One(Func1::Atan)),
    ("atan2", Func::Two(Func2::Atan2)),
    ("sinh", Func::One(Func1::Sinh)),
    ("cosh", Func::One(Func1::Cosh)),
    ("tanh", Func::One(Func1::Tanh)),
    ("exp", Func::One(Func1::Exp)),
    ("ln", Func::One(Func1::Ln)),
    ("log", Func::One(Func1::Ln)),
    ("sqrt", Func::One(Func1::Sqrt)),
    ("abs", Func::One(Func1::Abs)),
    ("pow", Func::Two(Func2::Pow)),
    ("min", Func::Two(Func2::Min)),
    ("max", Func::Two(Func2::Max)),
];

fn function_named(name: &str) -> Option<Func> {
    FUNCTIONS.iter().find(|(n, _)| *n == name).map(|(_, f)| *f)
}

fn function_list() -> String {
    FUNCTIONS.map(|(n, _)| n).join(", ")
}

/// One instruction of the post-order (postfix) program an expression compiles to.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Op {
    Const(f64),
    U,
    V,
    Neg,
    Add,
    Sub,
    Mul,
    Div,
    /// `a^n`, constant integer exponent.
    PowI(i32),
    /// `a^c`, constant non-integer exponent.
    PowF(f64),
    /// `a^b`, variable exponent: `exp(b ln a)`.
    Pow,
    F1(Func1),
    F2(Func2),
}

impl Op {
    /// How many operands the instruction pops (it always pushes one value).
    fn arity(self) -> usize {
        match self {
            Op::Const(_) | Op::U | Op::V => 0,
            Op::Neg | Op::PowI(_) | Op::PowF(_) | Op::F1(_) => 1,
            Op::Add | Op::Sub | Op::Mul | Op::Div | Op::Pow | Op::F2(_) => 2,
        }
    }
}

/// The largest integer exponent (in magnitude) raised with `powi`. The
/// hyper-dual `powi` forms its derivative coefficients n (n − 1) in `i32`,
/// which overflows past 46 340 (a panic with overflow checks, wrong second
/// derivatives without); a larger integer exponent goes to `powf_exact`,
/// which is exact at integers (and negative bases) too.
pub const MAX_POWI: i32 = 1024;

/// The instruction for `base ^ c` with a constant exponent `c`.
fn const_power(c: f64) -> Op {
    if c.fract() == 0.0 && c.abs() <= MAX_POWI as f64 {
        Op::PowI(c as i32)
    } else {
        Op::PowF(c)
    }
}

/// `x^n` for a constant real `n`, exact to every order the number type carries:
/// the Taylor polynomial of t ↦ t^n at the real part, evaluated at the
/// (nilpotent) dual part. Unlike a chain rule written with `x^(n-3)`, it stays
/// finite where the derivatives are finite, e.g. `u^2.5` at `u = 0`.
fn powf_exact<D: Scalar>(x: D, n: f64) -> D {
    let x0 = x.re();
    let mut result = D::from(x0.powf(n));
    if D::NDERIV == 0 {
        return result;
    }
    let h = x - x0;
    let mut hk = D::one();
    let mut coeff = 1.0;
    for k in 1..=D::NDERIV {
        coeff *= (n - (k - 1) as f64) / k as f64;
        hk *= h;
        result += hk * (coeff * x0.powf(n - k as f64));
    }
    result
}

/// `tanh` that stays finite for large arguments (`sinh/cosh` overflows past ~710).
fn tanh<D: Scalar>(x: D) -> D {
    if x.re() >= 0.0 {
        let m = (x * -2.0).exp_m1();
        -m / (m + 2.0)
    } else {
        let m = (x * 2.0).exp_m1();
        m / (m + 2.0)
    }
}

/// `atan2(y, x)` with exact derivatives everywhere but the origin, also on the
/// axis x = 0 (where `atan(y / x)` would divide by zero): the derivatives come
/// from `atan(y / x)` or `-atan(x / y)`, whichever quotient is bounded, and the
/// real part from `f64::atan2`.
fn atan2<D: Scalar>(y: D, x: D) -> D {
    let (y0, x0) = (y.re(), x.re());
    let t = if x0.abs() >= y0.abs() {
        if x0 == 0.0 {
            // the origin: no derivative exists
            return y.atan2(x);
        }
        (y / x).atan()
    } else {
        -(x / y).atan()
    };
    t - t.re() + y0.atan2(x0)
}

fn apply1<D: Scalar>(op: Op, a: D) -> D {
    match op {
        Op::Neg => -a,
        Op::PowI(n) => a.powi(n),
        Op::PowF(c) => powf_exact(a, c),
        Op::F1(f) => match f {
            Func1::Sin => a.sin(),
            Func1::Cos => a.cos(),
            Func1::Tan => a.tan(),
            Func1::Asin => a.asin(),
            Func1::Acos => a.acos(),
            Func1::Atan => a.atan(),
            Func1::Sinh => a.sinh(),
            Func1::Cosh => a.cosh(),
            Func1::Tanh => tanh(a),
            Func1::Exp => a.exp(),
            Func1::Ln => a.ln(),
            Func1::Sqrt => a.sqrt(),
            Func1::Abs => {
                if a.re() < 0.0 {
                    -a
                } else {
                    a
                }
            }
        },
        _ => unreachable!("{op:?} is not a one-operand instruction"),
    }
}

/// `b` if `take_b`, else `a`; a NaN argument wins, so that it is not hidden.
fn select<D: Scalar>(a: D, b: D, take_b: bool) -> D {
    if a.re().is_nan() {
        a
    } else if b.re().is_nan() || take_b {
        b
    } else {
        a
    }
}

fn apply2<D: Scalar>(op: Op, a: D, b: D) -> D {
    match op {
        Op::Add => a + b,
        Op::Sub => a - b,
        Op::Mul => a * b,
        Op::Div => a / b,
        Op::Pow | Op::F2(Func2::Pow) => (b * a.ln()).exp(),
        Op::F2(Func2::Atan2) => atan2(a, b),
        Op::F2(Func2::Min) => select(a, b, b.re() < a.re()),
        Op::F2(Func2::Max) => select(a, b, b.re() > a.re()),
        _ => unreachable!("{op:?} is not a two-operand instruction"),
    }
}

/// A parsed expression in `u` and `v`.
///
/// It is stored as its syntax tree in post-order (a postfix program), with
/// constant sub-trees already folded, so that evaluation needs neither recursion
/// nor allocation for ordinary expressions.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    source: String,
    code: Vec<Op>,
    /// The deepest the evaluation stack gets.
    stack: usize,
}

impl Expr {
    /// Parses an expression (grammar in the [module documentation](self)).
    pub fn parse(src: &str) -> Result<Expr, ExprError> {
        let len = src.chars().count();
        if len > MAX_EXPRESSION_LEN {
            return Err(ExprError::new(
                format!(
                    "expression is too long: {len} characters, the limit is {MAX_EXPRESSION_LEN}"
                ),
                MAX_EXPRESSION_LEN + 1,
            ));
        }
        let mut p = Parser::new(src);
        p.advance()?;
        if p.tok == Tok::End {
            return Err(ExprError::new("empty expression", 1));
        }
        p.expr()?;
        match p.tok {
            Tok::End => {}
            Tok::Sym(')') => return Err(p.error("unmatched ')'")),
            Tok::Sym(',') => return Err(p.error("',' outside the arguments of a function")),
            _ => {
                let hint = match p.tok {
                    Tok::Num(_) | Tok::Name(_) | Tok::Sym('(') => {
                        " (there is no implicit multiplication: write '*')"
                    }
                    _ => "",
                };
                return Err(p.error(format!(
                    "expected an operator (+ - * / ^) or the end of the expression, found {}{hint}",
                    p.describe()
                )));
            }
        }
        let code = p.code;
        let mut height = 0usize;
        let mut stack = 0usize;
        for op in &code {
            height = height + 1 - op.arity();
            stack = stack.max(height);
        }
        debug_assert_eq!(height, 1);
        Ok(Expr {
            source: src.trim().to_string(),
            code,
            stack,
        })
    }

    /// The expression text as given (without surrounding whitespace).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The value, if the expression does not depend on `u` or `v`.
    pub fn constant(&self) -> Option<f64> {
        match self.code[..] {
            [Op::Const(c)] => Some(c),
            _ => None,
        }
    }

    /// Evaluates the expression at (u, v) over any number type; over hyper-dual
    /// numbers this gives exact derivatives.
    pub fn eval<D: Scalar>(&self, u: D, v: D) -> D {
        const INLINE: usize = 16;
        if self.stack <= INLINE {
            let mut stack = [D::zero(); INLINE];
            self.run(&mut stack, u, v)
        } else {
            let mut stack = vec![D::zero(); self.stack];
            self.run(&mut stack, u, v)
        }
    }

    fn run<D: Scalar>(&self, stack: &mut [D], u: D, v: D) -> D {
        let mut n = 0;
        for &op in &self.code {
            match op.arity() {
                0 => {
                    stack[n] = match op {
                        Op::Const(c) => D::from(c),
                        Op::U => u,
                        _ => v,
                    };
                    n += 1;
                }
                1 => stack[n - 1] = apply1(op, stack[n - 1]),
                _ => {
                    n -= 1;
                    stack[n - 1] = apply2(op, stack[n - 1], stack[n]);
                }
            }
        }
        stack[0]
    }
}

impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.source)
    }
}

impl std::str::FromStr for Expr {
    type Err = ExprError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Expr::parse(s)
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    /// One of `+ - * / ^ ( ) ,`.
    Sym(char),
    End,
}

/// Recursive-descent parser that emits the postfix program as it goes, folding
/// constants on the way. Every recursion passes through [`Parser::enter`], so
/// the depth of recursion is bounded by [`MAX_NESTING_DEPTH`].
struct Parser {
    chars: Vec<char>,
    /// Index of the next unread character.
    next: usize,
    /// The current token, its 1-based position and the index one past its end.
    tok: Tok,
    pos: usize,
    end: usize,
    depth: usize,
    code: Vec<Op>,
}

impl Parser {
    fn new(src: &str) -> Self {
        Self {
            chars: src.chars().collect(),
            next: 0,
            tok: Tok::End,
            pos: 1,
            end: 0,
            depth: 0,
            code: Vec::new(),
        }
    }

    fn error(&self, message: impl Into<String>) -> ExprError {
        ExprError::new(message, self.pos)
    }

    /// The current token for a message: `'*'`, `'sin'` or "the end of the expression".
    fn describe(&self) -> String {
        match self.tok {
            Tok::End => "the end of the expression".to_string(),
            _ => {
                let text: String = self.chars[self.pos - 1..self.end].iter().collect();
                format!("'{text}'")
            }
        }
    }

    /// Reads the next token.
    fn advance(&mut self) -> Result<(), ExprError> {
        let c = &self.chars;
        let mut i = self.next;
        while i < c.len() && c[i].is_whitespace() {
            i += 1;
        }
        let start = i;
        self.pos = start + 1;
        if i == c.len() {
            self.tok = Tok::End;
            self.end = i;
            self.next = i;
            return Ok(());
        }
        let first = c[i];
        let tok = if first.is_ascii_digit() || first == '.' {
            while i < c.len() && (c[i].is_ascii_digit() || c[i] == '.') {
                i += 1;
            }
            if i < c.len() && (c[i] == 'e' || c[i] == 'E') {
                i += 1;
                if i < c.len() && (c[i] == '+' || c[i] == '-') {
                    i += 1;
                }
                let digits = i;
                while i < c.len() && c[i].is_ascii_digit() {
                    i += 1;
                }
                if i == digits {
                    let text: String = c[start..i].iter().collect();
                    return Err(
                        self.error(format!("bad number '{text}': the exponent has no digits"))
                    );
                }
            }
            let text: String = c[start..i].iter().collect();
            match text.parse::<f64>() {
                Ok(x) if x.is_finite() => Tok::Num(x),
                Ok(_) => return Err(self.error(format!("bad number '{text}': too large"))),
                Err(_) => return Err(self.error(format!("bad number '{text}'"))),
            }
        } else if first.is_alphabetic() || first == '_' {
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            Tok::Name(c[start..i].iter().collect())
        } else if "+-*/^(),".contains(first) {
            i += 1;
            Tok::Sym(first)
        } else {
            return Err(self.error(format!("unexpected character '{first}'")));
        };
        self.tok = tok;
        self.end = i;
        self.next = i;
        Ok(())
    }

    /// Enters one level of nesting opened by the current token.
    fn enter(&mut self) -> Result<(), ExprError> {
        self.depth += 1;
        if self.depth > MAX_NESTING_DEPTH {
            return Err(self.error(format!(
                "expression is nested too deeply: more than {MAX_NESTING_DEPTH} levels of \
                 parentheses, function calls, signs and powers"
            )));
        }
        Ok(())
    }

    fn leave(&mut self) {
        self.depth -= 1;
    }

    /// Appends an instruction, folding it into a constant if its operands are.
    /// An operand that is a constant is a single `Const` instruction, so the
    /// operands of an n-ary instruction are constants exactly when the last n
    /// instructions are.
    fn emit(&mut self, op: Op) {
        let n = self.code.len();
        let folded = match (op.arity(), &self.code[..]) {
            (1, [.., Op::Const(a)]) => Some(apply1(op, *a)),
            (2, [.., Op::Const(a), Op::Const(b)]) => Some(apply2(op, *a, *b)),
            _ => None,
        };
        match folded {
            Some(c) => {
                self.code.truncate(n - op.arity());
                self.code.push(Op::Const(c));
            }
            None => self.code.push(op),
        }
    }

    /// Appends `a ^ b` for the two operands on top.
    fn emit_power(&mut self) {
        if let Some(&Op::Const(b)) = self.code.last() {
            self.code.pop();
            self.emit(const_power(b));
        } else {
            self.code.push(Op::Pow);
        }
    }

    fn expect_close(&self, open: usize) -> Result<(), ExprError> {
        match self.tok {
            Tok::Sym(')') => Ok(()),
            Tok::End => Err(self.error(format!("expected ')' to close '(' opened at {open}"))),
            _ => Err(self.error(format!(
                "expected ')' to close '(' opened at {open}, found {}",
                self.describe()
            ))),
        }
    }

    fn expr(&mut self) -> Result<(), ExprError> {
        self.term()?;
        loop {
            let op = match self.tok {
                Tok::Sym('+') => Op::Add,
                Tok::Sym('-') => Op::Sub,
                _ => return Ok(()),
            };
            self.advance()?;
            self.term()?;
            self.emit(op);
        }
    }

    fn term(&mut self) -> Result<(), ExprError> {
        self.unary()?;
        loop {
            let op = match self.tok {
                Tok::Sym('*') => Op::Mul,
                Tok::Sym('/') => Op::Div,
                _ => return Ok(()),
            };
            self.advance()?;
            if op == Op::Mul && self.tok == Tok::Sym('*') {
                return Err(self.error("unexpected '*': write powers with '^', not '**'"));
            }
            self.unary()?;
            self.emit(op);
        }
    }

    fn unary(&mut self) -> Result<(), ExprError> {
        let negate = match self.tok {
            Tok::Sym('-') => true,
            Tok::Sym('+') => false,
            _ => return self.power(),
        };
        self.enter()?;
        self.advance()?;
        self.unary()?;
        self.leave();
        if negate {
            self.emit(Op::Neg);
        }
        Ok(())
    }

    fn power(&mut self) -> Result<(), ExprError> {
        self.atom()?;
        if self.tok == Tok::Sym('^') {
            self.enter()?;
            self.advance()?;
            self.unary()?;
            self.leave();
            self.emit_power();
        }
        Ok(())
    }

    fn atom(&mut self) -> Result<(), ExprError> {
        match self.tok.clone() {
            Tok::Num(x) => {
                self.advance()?;
                self.code.push(Op::Const(x));
                Ok(())
            }
            Tok::Name(name) => {
                let at = self.pos;
                self.advance()?;
                if self.tok == Tok::Sym('(') {
                    self.call(&name, at)
                } else {
                    self.name(&name, at)
                }
            }
            Tok::Sym('(') => {
                let open = self.pos;
                self.enter()?;
                self.advance()?;
                if self.tok == Tok::Sym(')') {
                    return Err(self.error(format!("empty parentheses opened at {open}")));
                }
                self.expr()?;
                self.expect_close(open)?;
                self.advance()?;
                self.leave();
                Ok(())
            }
            Tok::End => Err(self.error(
                "unexpected end of the expression: expected a number, a variable, \
                 a function call or '('",
            )),
            _ => Err(self.error(format!(
                "expected a number, a variable, a function call or '(', found {}",
                self.describe()
            ))),
        }
    }

    /// A name not followed by `(`: a variable or a constant.
    fn name(&mut self, name: &str, at: usize) -> Result<(), ExprError> {
        let op = match name {
            "u" | "x" => Op::U,
            "v" | "y" => Op::V,
            "pi" => Op::Const(PI),
            "e" => Op::Const(E),
            _ if function_named(name).is_some() => {
                return Err(ExprError::new(
                    format!(
                        "'{name}' is a function: write its argument in parentheses, {name}(...)"
                    ),
                    at,
                ));
            }
            _ => {
                return Err(ExprError::new(
                    format!(
                        "unknown identifier '{name}' (allowed: the variables u, v or x, y, \
                         the constants pi, e and the functions {})",
                        function_list()
                    ),
                    at,
                ));
            }
        };
        self.code.push(op);
        Ok(())
    }

    /// A call `name(args)`; the current token is the `(`.
    fn call(&mut self, name: &str, at: usize) -> Result<(), ExprError> {
        let Some(func) = function_named(name) else {
            let message = match name {
                "u" | "v" | "x" | "y" | "pi" | "e" => format!(
                    "'{name}' is not a function; there is no implicit multiplication, \
                     write {name}*(...)"
                ),
                _ => format!("unknown function '{name}' (functions: {})", function_list()),
            };
            return Err(ExprError::new(message, at));
        };
        let open = self.pos;
        self.enter()?;
        self.advance()?;
        let mut count = 0usize;
        if self.tok != Tok::Sym(')') {
            loop {
                self.expr()?;
                count += 1;
                if self.tok != Tok::Sym(',') {
                    break;
                }
                self.advance()?;
            }
        }
        self.expect_close(open)?;
        self.advance()?;
        self.leave();
        let (arity, op) = match func {
            Func::One(f) => (1, Op::F1(f)),
            Func::Two(f) => (2, Op::F2(f)),
        };
        if count != arity {
            let s = if arity == 1 { "" } else { "s" };
            return Err(ExprError::new(
                format!("{name} takes {arity} argument{s}, got {count}"),
                at,
            ));
        }
        match op {
            Op::F2(Func2::Pow) => self.emit_power(),
            _ => self.emit(op),
        }
        Ok(())
    }
}

/// Checks that a surface flagged periodic closes on itself: x(u0, v) = x(u1, v)
/// (and likewise in v) at the sample points, up to rounding.
fn check_closed(surface: &dyn Surface, n: usize) -> Result<(), SurfaceError> {
    let d = surface.domain();
    let [pu, pv] = surface.periodic();
    let close = |a: [f64; 3], b: [f64; 3]| {
        let scale = a.iter().chain(&b).fold(1.0_f64, |m, c| m.max(c.abs()));
        a.iter().zip(&b).all(|(p, q)| (p - q).abs() <= 1e-9 * scale)
    };
    for i in 0..n {
        let t = i as f64 / (n - 1) as f64;
        if pu {
            let v = d.v0 + d.height() * t;
            let (a, b) = (surface.position(d.u0, v), surface.position(d.u1, v));
            if !close(a, b) {
                return Err(SurfaceError::Domain(format!(
                    "the surface is marked periodic in u but does not close: \
                     x(u0, v) = {a:?} and x(u1, v) = {b:?} at v = {v}"
                )));
            }
        }
        if pv {
            let u = d.u0 + d.width() * t;
            let (a, b) = (surface.position(u, d.v0), surface.position(u, d.v1));
            if !close(a, b) {
                return Err(SurfaceError::Domain(format!(
                    "the surface is marked periodic in v but does not close: \
                     x(u, v0) = {a:?} and x(u, v1) = {b:?} at u = {u}"
                )));
            }
        }
    }
    Ok(())
}

fn checked_domain(domain: Domain) -> Result<Domain, SurfaceError> {
    Domain::from_array(domain.as_array()).map_err(SurfaceError::Domain)
}

/// The graph z = f(u, v): x(u, v) = (u, v, f(u, v)).
#[derive(Clone, Debug)]
pub struct ExplicitSurface {
    f: Expr,
    domain: Domain,
}

impl ExplicitSurface {
    /// Parses `f` and checks that the graph is finite, with finite derivatives,
    /// on a sample grid of its domain.
    pub fn new(f: &str, domain: Domain) -> Result<Self, SurfaceError> {
        let domain = checked_domain(domain)?;
        let f = Expr::parse(f).map_err(|e| e.in_field("f"))?;
        let surface = Self { f, domain };
        check_regular(&surface, CHECK_GRID)?;
        Ok(surface)
    }

    /// The height function f.
    pub fn height(&self) -> &Expr {
        &self.f
    }
}

impl ParametricMap for ExplicitSurface {
    fn eval<D: Scalar>(&self, u: D, v: D) -> [D; 3] {
        [u, v, self.f.eval(u, v)]
    }
}

impl Surface for ExplicitSurface {
    fn domain(&self) -> Domain {
        self.domain
    }
    fn position(&self, u: f64, v: f64) -> [f64; 3] {
        self.eval(u, v)
    }
    fn jet(&self, u: f64, v: f64) -> Jet {
        jet_of(self, u, v)
    }
    fn info(&self) -> SurfaceInfo {
        SurfaceInfo {
            name: "explicit".to_string(),
            formula: format!("z = {}", self.f),
            domain: self.domain.as_array(),
            periodic_u: false,
            periodic_v: false,
            explicit: true,
        }
    }
}

/// A general patch x(u, v) = (x(u, v), y(u, v), z(u, v)) from three expressions.
#[derive(Clone, Debug)]
pub struct ParametricSurface {
    x: Expr,
    y: Expr,
    z: Expr,
    domain: Domain,
    periodic: [bool; 2],
}

impl ParametricSurface {
    /// Parses the three coordinate expressions and checks, on a sample grid of
    /// the domain, that the surface is finite and regular (x_u and x_v not
    /// parallel) and, if marked periodic in u or v, that it closes on itself.
    pub fn new(
        x: &str,
        y: &str,
        z: &str,
        domain: Domain,
        periodic: [bool; 2],
    ) -> Result<Self, SurfaceError> {
        let domain = checked_domain(domain)?;
        let surface = Self {
            x: Expr::parse(x).map_err(|e| e.in_field("x"))?,
            y: Expr::parse(y).map_err(|e| e.in_field("y"))?,
            z: Expr::parse(z).map_err(|e| e.in_field("z"))?,
            domain,
            periodic,
        };
        check_regular(&surface, CHECK_GRID)?;
        check_closed(&surface, CHECK_GRID)?;
        Ok(surface)
    }

    /// The coordinate expressions x, y, z.
    pub fn coordinates(&self) -> [&Expr; 3] {
        [&self.x, &self.y, &self.z]
    }
}

impl ParametricMap for ParametricSurface {
    fn eval<D: Scalar>(&self, u: D, v: D) -> [D; 3] {
        [self.x.eval(u, v), self.y.eval(u, v), self.z.eval(u, v)]
    }
}

impl Surface for ParametricSurface {
    fn domain(&self) -> Domain {
        self.domain
    }
    fn periodic(&self) -> [bool; 2] {
        self.periodic
    }
    fn position(&self, u: f64, v: f64) -> [f64; 3] {
        self.eval(u, v)
    }
    fn jet(&self, u: f64, v: f64) -> Jet {
        jet_of(self, u, v)
    }
    fn info(&self) -> SurfaceInfo {
        SurfaceInfo {
            name: "parametric".to_string(),
            formula: format!("x = ({}, {}, {})", self.x, self.y, self.z),
            domain: self.domain.as_array(),
            periodic_u: self.periodic[0],
            periodic_v: self.periodic[1],
            explicit: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::Builtin;
    use super::*;

    fn value(src: &str) -> f64 {
        let e = Expr::parse(src).unwrap_or_else(|e| panic!("{src}: {e}"));
        e.eval(0.0, 0.0)
    }

    fn err(src: &str) -> ExprError {
        match Expr::parse(src) {
            Ok(e) => panic!("{src:?} parsed as {e:?}"),
            Err(e) => e,
        }
    }

    /// The jet of z = f(u, v) at (u, v), with no check of the domain.
    fn jet(src: &str, u: f64, v: f64) -> Jet {
        let f = Expr::parse(src).unwrap_or_else(|e| panic!("{src}: {e}"));
        let s = ExplicitSurface {
            f,
            domain: Domain::new(-1.0, 1.0, -1.0, 1.0),
        };
        jet_of(&s, u, v)
    }

    fn close(what: &str, got: f64, want: f64) {
        let tol = 1e-13 * want.abs().max(1.0);
        assert!(
            (got - want).abs() <= tol,
            "{what}: got {got}, want {want} (diff {:e})",
            got - want
        );
    }

    /// Checks f, f_u and f_uu of a function of u alone at u.
    fn check_1d(src: &str, u: f64, f: f64, fu: f64, fuu: f64) {
        let j = jet(src, u, 0.3);
        close(&format!("{src} at {u}"), j.x[2], f);
        close(&format!("d/du {src} at {u}"), j.xu[2], fu);
        close(&format!("d2/du2 {src} at {u}"), j.xuu[2], fuu);
        close(&format!("d/dv {src}"), j.xv[2], 0.0);
        close(&format!("d2/dudv {src}"), j.xuv[2], 0.0);
        close(&format!("d2/dv2 {src}"), j.xvv[2], 0.0);
        // positions over f64 agree with the real part over hyper-duals
        let e = Expr::parse(src).unwrap();
        close(&format!("f64 {src}"), e.eval(u, 0.3), f);
    }

    /// Checks all of a function of (u, v): [f, f_u, f_v, f_uu, f_uv, f_vv].
    fn check_2d(src: &str, u: f64, v: f64, want: [f64; 6]) {
        let j = jet(src, u, v);
        let got = [j.x[2], j.xu[2], j.xv[2], j.xuu[2], j.xuv[2], j.xvv[2]];
        let names = ["f", "f_u", "f_v", "f_uu", "f_uv", "f_vv"];
        for k in 0..6 {
            close(
                &format!("{} of {src} at ({u}, {v})", names[k]),
                got[k],
                want[k],
            );
        }
        close(
            &format!("f64 {src}"),
            Expr::parse(src).unwrap().eval(u, v),
            want[0],
        );
    }

    #[test]
    fn precedence_and_associativity() {
        assert_eq!(value("2^3^2"), 512.0);
        assert_eq!(value("(2^3)^2"), 64.0);
        assert_eq!(value("-2^2"), -4.0);
        assert_eq!(value("(-2)^2"), 4.0);
        assert_eq!(value("1-2-3"), -4.0);
        assert_eq!(value("8/2/2"), 2.0);
        assert_eq!(value("2^-1"), 0.5);
        assert_eq!(value("2*3+4*5"), 26.0);
        assert_eq!(value("2+3*4^2"), 50.0);
        assert_eq!(value("-3*-2"), 6.0);
        assert_eq!(value("--2"), 2.0);
        assert_eq!(value("+2 - +3"), -1.0);
        assert_eq!(value("2*-3^2"), -18.0);
        assert_eq!(value("1 - -1"), 2.0);
        assert_eq!(value("  ( 1 +\t2 )\n* 3 "), 9.0);
    }

    #[test]
    fn numbers_and_constants() {
        assert_eq!(value("123"), 123.0);
        assert_eq!(value("1.5"), 1.5);
        assert_eq!(value(".5"), 0.5);
        assert_eq!(value("1."), 1.0);
        assert_eq!(value("1e-3"), 1e-3);
        assert_eq!(value("2.5E+4"), 2.5e4);
        assert_eq!(value("2e3"), 2000.0);
        assert_eq!(value("pi"), PI);
        assert_eq!(value("e"), E);
        assert_eq!(value("ln(e)"), 1.0);
        assert_eq!(value("log(e^2)"), 2.0);
        assert_eq!(value("(-2)^3"), -8.0);
        assert_eq!(value("pow(-2, 3)"), -8.0);
        assert_eq!(value("(-2)^-3"), -0.125);
    }

    #[test]
    fn variables_and_aliases() {
        let e = Expr::parse("u - 2*v").unwrap();
        assert_eq!(e.eval(3.0, 1.0), 1.0);
        let a = Expr::parse("x - 2*y").unwrap();
        assert_eq!(a.eval(3.0, 1.0), 1.0);
        assert_eq!(e.source(), "u - 2*v");
        assert_eq!(Expr::parse("  u ").unwrap().to_string(), "u");
    }

    #[test]
    fn constants_are_folded() {
        let e = Expr::parse("2*pi*sin(pi/6) + max(1, 2)^2").unwrap();
        assert_eq!(e.code.len(), 1);
        close(
            "folded",
            e.constant().unwrap(),
            2.0 * PI * (PI / 6.0).sin() + 4.0,
        );
        // u * (2 * 3): the constant factor is folded, the variable is not
        let e = Expr::parse("u*(2*3)").unwrap();
        assert_eq!(e.code, vec![Op::U, Op::Const(6.0), Op::Mul]);
        assert_eq!(e.constant(), None);
        // a constant exponent becomes an instruction of its own
        assert_eq!(
            Expr::parse("u^(1+2)").unwrap().code,
            vec![Op::U, Op::PowI(3)]
        );
        assert_eq!(
            Expr::parse("pow(u, -1/2)").unwrap().code,
            vec![Op::U, Op::PowF(-0.5)]
        );
        assert_eq!(
            Expr::parse("u^v").unwrap().code,
            vec![Op::U, Op::V, Op::Pow]
        );
    }

    #[test]
    fn one_argument_functions_and_their_derivatives() {
        let x = 0.37_f64;
        let (s, c) = x.sin_cos();
        check_1d("sin(u)", x, s, c, -s);
        check_1d("cos(u)", x, c, -s, -c);
        let t = x.tan();
        check_1d("tan(u)", x, t, 1.0 + t * t, 2.0 * t * (1.0 + t * t));
        let w = 1.0 - x * x;
        check_1d("asin(u)", x, x.asin(), 1.0 / w.sqrt(), x / w.powf(1.5));
        check_1d("acos(u)", x, x.acos(), -1.0 / w.sqrt(), -x / w.powf(1.5));
        let q = 1.0 + x * x;
        check_1d("atan(u)", x, x.atan(), 1.0 / q, -2.0 * x / (q * q));
        check_1d("sinh(u)", x, x.sinh(), x.cosh(), x.sinh());
        check_1d("cosh(u)", x, x.cosh(), x.sinh(), x.cosh());
        for x in [x, -x, 3.0] {
            let t = x.tanh();
            check_1d("tanh(u)", x, t, 1.0 - t * t, -2.0 * t * (1.0 - t * t));
        }
        check_1d("exp(u)", x, x.exp(), x.exp(), x.exp());
        check_1d("ln(u)", x, x.ln(), 1.0 / x, -1.0 / (x * x));
        check_1d("log(u)", x, x.ln(), 1.0 / x, -1.0 / (x * x));
        check_1d(
            "sqrt(u)",
            x,
            x.sqrt(),
            0.5 / x.sqrt(),
            -0.25 / (x * x.sqrt()),
        );
        check_1d("abs(u)", x, x, 1.0, 0.0);
        check_1d("abs(u)", -x, x, -1.0, 0.0);
        check_1d("abs(u^3)", -x, x.powi(3), -3.0 * x * x, 6.0 * x);
        // the aliases differentiate like the variables
        check_1d("sin(x)", x, s, c, -s);
    }

    #[test]
    fn tanh_is_finite_for_large_arguments() {
        check_1d("tanh(1000*u)", 0.9, 1.0, 0.0, 0.0);
        check_1d("tanh(1000*u)", -0.9, -1.0, 0.0, 0.0);
        // and accurate for tiny ones
        let x = 1e-10_f64;
        check_1d("tanh(u)", x, x.tanh(), 1.0 - x.tanh().powi(2), -2.0 * x);
    }

    #[test]
    fn powers_and_their_derivatives() {
        // constant integer exponents, exact at negative bases
        let x = -1.3_f64;
        check_1d("u^3", x, x.powi(3), 3.0 * x * x, 6.0 * x);
        check_1d("u^2", x, x * x, 2.0 * x, 2.0);
        check_1d("u^-2", x, x.powi(-2), -2.0 * x.powi(-3), 6.0 * x.powi(-4));
        check_1d("u^0", x, 1.0, 0.0, 0.0);
        check_1d("u^1", x, x, 1.0, 0.0);
        check_1d("pow(u, 5)", x, x.powi(5), 5.0 * x.powi(4), 20.0 * x.powi(3));
        check_1d("-u^2", x, -x * x, -2.0 * x, -2.0);
        // integer exponents past `MAX_POWI`: no i32 overflow in the derivative
        // coefficients (fuzz/regressions/expression/powi-overflow), exact values
        check_1d("u^46341", 1.0, 1.0, 46341.0, 46341.0 * 46340.0);
        let n = 49284.0; // 222^2
        check_2d(
            "v^222^2^1",
            0.5,
            1.0,
            [1.0, 0.0, n, 0.0, 0.0, n * (n - 1.0)],
        );
        check_1d("u^-50001", -1.0, -1.0, -50001.0, -50001.0 * 50002.0);
        check_1d(
            "u^2147483647",
            1.0,
            1.0,
            2147483647.0,
            2147483647.0 * 2147483646.0,
        );
        // constant real exponents
        let x = 2.1_f64;
        check_1d("u^1.5", x, x.powf(1.5), 1.5 * x.sqrt(), 0.75 / x.sqrt());
        check_1d(
            "u^(-1/3)",
            x,
            x.powf(-1.0 / 3.0),
            -1.0 / 3.0 * x.powf(-4.0 / 3.0),
            4.0 / 9.0 * x.powf(-7.0 / 3.0),
        );
        // u^2.5 is twice differentiable at 0
        check_1d("u^2.5", 0.0, 0.0, 0.0, 0.0);
        check_1d("u^3.5", 0.0, 0.0, 0.0, 0.0);
        // u^1.5 is not: its second derivative is infinite there
        let j = jet("u^1.5", 0.0, 0.0);
        assert!(!j.xuu[2].is_finite());
        assert_eq!(Expr::parse("u^1.5").unwrap().eval(0.0, 0.0), 0.0);
        // constant base, variable exponent: 2^u = exp(u ln 2)
        let l = 2.0_f64.ln();
        let x = 0.7_f64;
        check_1d(
            "2^u",
            x,
            2.0_f64.powf(x),
            l * 2.0_f64.powf(x),
            l * l * 2.0_f64.powf(x),
        );
        check_1d("e^u", x, x.exp(), x.exp(), x.exp());
    }

    #[test]
    fn variable_exponent_and_its_derivatives() {
        let (u, v) = (1.7_f64, 0.6_f64);
        let p = u.powf(v);
        let l = u.ln();
        let want = [
            p,
            v * u.powf(v - 1.0),
            p * l,
            v * (v - 1.0) * u.powf(v - 2.0),
            u.powf(v - 1.0) * (1.0 + v * l),
            p * l * l,
        ];
        check_2d("u^v", u, v, want);
        check_2d("pow(u, v)", u, v, want);
        check_2d("x^y", u, v, want);
    }

    #[test]
    fn atan2_and_its_derivatives() {
        // atan2(v, u) is the polar angle of (u, v)
        for (u, v) in [
            (0.8, 0.3),
            (-0.8, 0.3),
            (-0.8, -0.3),
            (0.2, -0.9),
            (0.0, 0.7),
            (0.0, -0.7),
            (-0.5, 0.0),
        ] {
            let r2: f64 = u * u + v * v;
            let r4 = r2 * r2;
            let want = [
                f64::atan2(v, u),
                -v / r2,
                u / r2,
                2.0 * u * v / r4,
                (v * v - u * u) / r4,
                -2.0 * u * v / r4,
            ];
            check_2d("atan2(v, u)", u, v, want);
        }
        assert_eq!(value("atan2(1, -1)"), 0.75 * PI);
    }

    #[test]
    fn min_max_choose_a_branch() {
        let (u, v) = (0.4_f64, -0.2_f64);
        // min(u^2, v) = v here, max(u^2, v) = u^2
        check_2d("min(u^2, v)", u, v, [v, 0.0, 1.0, 0.0, 0.0, 0.0]);
        check_2d("max(u^2, v)", u, v, [u * u, 2.0 * u, 0.0, 2.0, 0.0, 0.0]);
        check_2d("min(u*v, 1)", u, v, [u * v, v, u, 0.0, 1.0, 0.0]);
        check_2d("max(u*v, 1)", u, v, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        // a NaN argument is not hidden
        assert!(
            Expr::parse("min(sqrt(u), 1)")
                .unwrap()
                .eval(-1.0_f64, 0.0)
                .is_nan()
        );
        assert!(
            Expr::parse("max(1, sqrt(u))")
                .unwrap()
                .eval(-1.0_f64, 0.0)
                .is_nan()
        );
    }

    #[test]
    fn compound_expression_derivatives() {
        // f = u^2 v + sin(u v)
        let (u, v) = (0.9_f64, -0.4_f64);
        let (s, c) = (u * v).sin_cos();
        check_2d(
            "u^2*v + sin(u*v)",
            u,
            v,
            [
                u * u * v + s,
                2.0 * u * v + v * c,
                u * u + u * c,
                2.0 * v - v * v * s,
                2.0 * u + c - u * v * s,
                -u * u * s,
            ],
        );
        // f = exp(-u^2 - v^2) / (1 + u)
        let g = (-u * u - v * v).exp();
        let h = 1.0 + u;
        check_2d(
            "exp(-u^2 - v^2) / (1 + u)",
            u,
            v,
            [
                g / h,
                g * (-2.0 * u / h - 1.0 / (h * h)),
                -2.0 * v * g / h,
                g * ((4.0 * u * u - 2.0) / h + 4.0 * u / (h * h) + 2.0 / (h * h * h)),
                -2.0 * v * g * (-2.0 * u / h - 1.0 / (h * h)),
                g * (4.0 * v * v - 2.0) / h,
            ],
        );
    }

    #[test]
    fn explicit_monkey_saddle_matches_builtin() {
        let b = Builtin::MonkeySaddle;
        let s = ExplicitSurface::new("x^3-3*x^2*y", b.domain()).unwrap();
        for (u, v) in [
            (0.3, -0.7),
            (-1.0, 1.0),
            (0.0, 0.0),
            (0.77, 0.12),
            (-0.5, -0.25),
        ] {
            let (a, c) = (s.jet(u, v), b.jet(u, v));
            let pairs = [
                (a.x, c.x),
                (a.xu, c.xu),
                (a.xv, c.xv),
                (a.xuu, c.xuu),
                (a.xuv, c.xuv),
                (a.xvv, c.xvv),
            ];
            for (p, q) in pairs {
                for k in 0..3 {
                    assert!((p[k] - q[k]).abs() < 1e-13, "at ({u}, {v}): {a:?} vs {c:?}");
                }
            }
            let (g, h) = (
                crate::solver::surface::height_gradient(&s.jet(u, v)),
                crate::solver::surface::height_gradient(&b.jet(u, v)),
            );
            assert!((g[0] - h[0]).abs() < 1e-13 && (g[1] - h[1]).abs() < 1e-13);
        }
        let info = s.info();
        assert_eq!(info.name, "explicit");
        assert_eq!(info.formula, "z = x^3-3*x^2*y");
        assert!(info.explicit && !info.periodic_u && !info.periodic_v);
        assert_eq!(info.domain, [-1.0, 1.0, -1.0, 1.0]);
    }

    #[test]
    fn parametric_corkscrew_matches_builtin() {
        let b = Builtin::Corkscrew;
        let s = ParametricSurface::new(
            "cos(v)*cos(u)",
            "cos(v)*sin(u)",
            "sin(v)+u",
            b.domain(),
            [false, false],
        )
        .unwrap();
        for (u, v) in [(1.1, 0.4), (0.0, -1.5), (6.0, 1.2), (3.3, 0.0)] {
            let (a, c) = (s.jet(u, v), b.jet(u, v));
            let pairs = [
                (a.x, c.x),
                (a.xu, c.xu),
                (a.xv, c.xv),
                (a.xuu, c.xuu),
                (a.xuv, c.xuv),
                (a.xvv, c.xvv),
            ];
            for (p, q) in pairs {
                for k in 0..3 {
                    assert!((p[k] - q[k]).abs() < 1e-13, "at ({u}, {v}): {a:?} vs {c:?}");
                }
            }
            assert_eq!(s.position(u, v), a.x);
        }
        let info = s.info();
        assert_eq!(info.name, "parametric");
        assert!(!info.explicit);
        assert_eq!(info.formula, "x = (cos(v)*cos(u), cos(v)*sin(u), sin(v)+u)");
    }

    #[test]
    fn parametric_periodic_torus() {
        let tau = 2.0 * PI;
        let s = ParametricSurface::new(
            "(2 + 0.5*cos(v))*cos(u)",
            "(2 + 0.5*cos(v))*sin(u)",
            "0.5*sin(v)",
            Domain::new(0.0, tau, 0.0, tau),
            [true, true],
        )
        .unwrap();
        assert_eq!(s.periodic(), [true, true]);
        let info = s.info();
        assert!(info.periodic_u && info.periodic_v);
        let (a, c) = (s.jet(0.4, 2.0), Builtin::Torus.jet(0.4, 2.0));
        assert!((a.xuv[0] - c.xuv[0]).abs() < 1e-13);
    }

    #[test]
    fn error_positions_and_messages() {
        let e = err("sin(u");
        assert_eq!(e.position, 6);
        assert_eq!(e.message, "expected ')' to close '(' opened at 4");
        assert_eq!(
            e.to_string(),
            "expected ')' to close '(' opened at 4 at position 6"
        );

        let e = err("(u + v");
        assert_eq!((e.position, e.message.contains("opened at 1")), (7, true));

        let e = err("u + * v");
        assert_eq!(e.position, 5);
        assert!(e.message.contains("found '*'"), "{e}");

        let e = err("foo(u)");
        assert_eq!(e.position, 1);
        assert!(e.message.contains("unknown function 'foo'"), "{e}");
        assert!(e.message.contains("atan2"), "{e}");

        let e = err("2*w");
        assert_eq!(e.position, 3);
        assert!(e.message.contains("unknown identifier 'w'"), "{e}");
        assert!(e.message.contains("u, v"), "{e}");
        assert!(e.message.contains("pi"), "{e}");

        let e = err("atan2(u)");
        assert_eq!(e.message, "atan2 takes 2 arguments, got 1");
        assert_eq!(e.position, 1);
        let e = err("1 + sin(u, v)");
        assert_eq!(e.message, "sin takes 1 argument, got 2");
        assert_eq!(e.position, 5);
        assert_eq!(err("max()").message, "max takes 2 arguments, got 0");

        let e = err("u +");
        assert_eq!(e.position, 4);
        assert!(e.message.contains("unexpected end"), "{e}");

        let e = err("u v");
        assert_eq!(e.position, 3);
        assert!(e.message.contains("expected an operator"), "{e}");
        let e = err("2u");
        assert_eq!(e.position, 2);
        assert!(e.message.contains("implicit multiplication"), "{e}");
        let e = err("u)");
        assert_eq!((e.position, e.message.as_str()), (2, "unmatched ')'"));
        assert_eq!(err("u, v").position, 2);

        for empty in ["", "   ", "\n\t"] {
            let e = err(empty);
            assert_eq!((e.message.as_str(), e.position), ("empty expression", 1));
        }
        let e = err("()");
        assert_eq!(e.position, 2);
        assert!(e.message.contains("empty parentheses"), "{e}");

        for (bad, at) in [
            ("1.2.3", 1),
            ("u + 1e", 5),
            ("2.5E+", 1),
            ("1e999", 1),
            (".", 1),
        ] {
            let e = err(bad);
            assert!(e.message.starts_with("bad number"), "{bad}: {e}");
            assert_eq!(e.position, at, "{bad}: {e}");
        }

        let e = err("u # v");
        assert_eq!(
            (e.position, e.message.as_str()),
            (3, "unexpected character '#'")
        );
        let e = err("u ** 2");
        assert_eq!(e.position, 4);
        assert!(e.message.contains("'^'"), "{e}");
        let e = err("sin u");
        assert!(e.message.contains("is a function"), "{e}");
        let e = err("u(2)");
        assert!(e.message.contains("'u' is not a function"), "{e}");
        assert!(err("Sin(u)").message.contains("unknown function 'Sin'"));
        assert!(err("eval(u)").message.contains("unknown function"));
        assert!(err("__import__").message.contains("unknown identifier"));

        // positions count characters, not bytes
        let e = err("é + π");
        assert_eq!(e.position, 1);
        let e = err("u·v");
        assert_eq!(
            (e.position, e.message.as_str()),
            (2, "unexpected character '·'")
        );
        let e = err("ü + ww");
        assert_eq!(e.position, 1);
        let e = err("u + ww");
        assert_eq!(e.position, 5);
    }

    #[test]
    fn expression_errors_name_the_field() {
        let d = Domain::new(0.0, 1.0, 0.0, 1.0);
        match ExplicitSurface::new("sin(u", d) {
            Err(SurfaceError::Expression {
                field, position, ..
            }) => assert_eq!((field.as_str(), position), ("f", 6)),
            other => panic!("{other:?}"),
        }
        match ParametricSurface::new("u", "v", "w", d, [false; 2]) {
            Err(e @ SurfaceError::Expression { .. }) => {
                let text = e.to_string();
                assert!(
                    text.starts_with("expression 'z': unknown identifier 'w'"),
                    "{text}"
                );
                assert!(text.ends_with("at position 1"), "{text}");
            }
            other => panic!("{other:?}"),
        }
        match ParametricSurface::new("u", "v +", "0", d, [false; 2]) {
            Err(SurfaceError::Expression { field, .. }) => assert_eq!(field, "y"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn hostile_input_is_rejected_without_overflow() {
        for c in ['(', '-', '+'] {
            let s: String = std::iter::repeat_n(c, 10_000).collect();
            let e = err(&s);
            assert!(e.message.contains("too long"), "{e}");
        }
        // within the length limit, nesting is what stops them
        let deep = format!("{}u{}", "(".repeat(2000), ")".repeat(2000));
        let e = err(&deep);
        assert!(e.message.contains("nested too deeply"), "{e}");
        assert!(e.message.contains("64"), "{e}");
        assert_eq!(e.position, MAX_NESTING_DEPTH + 1);
        for hostile in [
            format!("{}u", "-".repeat(4000)),
            format!("{}u", "sin(".repeat(1000)),
            format!("u{}", "^u".repeat(2000)),
            format!("{}u", "- +".repeat(1300)),
            "(".repeat(4096),
        ] {
            let e = err(&hostile);
            assert!(e.message.contains("nested too deeply"), "{e}");
        }
        // exactly at the limit is fine
        let ok = format!("{}u{}", "(".repeat(64), ")".repeat(64));
        assert_eq!(Expr::parse(&ok).unwrap().eval(2.0, 0.0), 2.0);
        let ok = format!("{}u", "-".repeat(64));
        assert_eq!(Expr::parse(&ok).unwrap().eval(2.0, 0.0), 2.0);

        let long = "u".repeat(5000);
        let e = err(&long);
        assert!(
            e.message.contains("too long") && e.message.contains("4096"),
            "{e}"
        );
        assert_eq!(e.position, MAX_EXPRESSION_LEN + 1);
        // the length counts characters
        let wide = "π".repeat(MAX_EXPRESSION_LEN);
        assert!(!err(&wide).message.contains("too long"));
    }

    #[test]
    fn long_flat_expressions_evaluate_iteratively() {
        // left-deep: u+u+...+u with 2048 terms, 4095 characters
        let src = vec!["u"; 2048].join("+");
        assert!(src.len() <= MAX_EXPRESSION_LEN);
        let e = Expr::parse(&src).unwrap();
        assert_eq!(e.eval(1.0, 0.0), 2048.0);
        // right-deep through a deep evaluation stack: u*(u*(u*...)) within the
        // nesting limit, and many terms each needing stack
        let src = vec!["u*v"; 1000].join("+");
        let j = jet(&src, 0.5, 2.0);
        close("sum", j.x[2], 1000.0);
        close("sum_u", j.xu[2], 2000.0);
        close("sum_uv", j.xuv[2], 1000.0);
        let src = format!("{}u{}", "(1+".repeat(60), ")".repeat(60));
        let e = Expr::parse(&src).unwrap();
        assert!(e.stack > 16);
        assert_eq!(e.eval(1.0, 0.0), 61.0);
        close("deep stack derivative", jet(&src, 1.0, 0.0).xu[2], 1.0);
    }

    #[test]
    fn undefined_or_singular_surfaces_are_rejected() {
        let d = Domain::new(-1.0, 1.0, -1.0, 1.0);
        assert_eq!(
            ExplicitSurface::new("sqrt(u)", d).unwrap_err(),
            SurfaceError::NotFinite { u: -1.0, v: -1.0 }
        );
        assert!(matches!(
            ExplicitSurface::new("1/u", d),
            Err(SurfaceError::NotFinite { .. })
        ));
        // sqrt(u) on [0, 1] is finite but has an infinite slope at u = 0
        assert!(matches!(
            ExplicitSurface::new("sqrt(u)", Domain::new(0.0, 1.0, 0.0, 1.0)),
            Err(SurfaceError::NotFinite { u, .. }) if u == 0.0
        ));
        assert!(ExplicitSurface::new("sqrt(u)", Domain::new(0.5, 1.0, 0.0, 1.0)).is_ok());
        assert!(ExplicitSurface::new("u^2.5", Domain::new(0.0, 1.0, 0.0, 1.0)).is_ok());
        // x_u and x_v parallel everywhere
        assert!(matches!(
            ParametricSurface::new("u + v", "u + v", "0", d, [false; 2]),
            Err(SurfaceError::Singular { .. })
        ));
        // a cone is singular at its apex, which lies on the sample grid
        assert!(matches!(
            ParametricSurface::new("v*cos(u)", "v*sin(u)", "v", d, [false; 2]),
            Err(SurfaceError::Singular { v, .. }) if v == 0.0
        ));
        assert!(matches!(
            ExplicitSurface::new("u", Domain::new(1.0, 0.0, 0.0, 1.0)),
            Err(SurfaceError::Domain(_))
        ));
    }

    #[test]
    fn expr_is_shareable() {
        fn assert_traits<T: Clone + fmt::Debug + Send + Sync>() {}
        assert_traits::<Expr>();
        assert_traits::<ExplicitSurface>();
        assert_traits::<ParametricSurface>();
        let e: Expr = "u*v".parse().unwrap();
        let c = e.clone();
        assert_eq!(e, c);
    }
}
