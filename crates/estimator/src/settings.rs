//! Every configuration of the core, field by field: the one table that the bindings, the files and
//! the documentation read.
//!
//! Each configuration struct implements [`Settings`]: [`Settings::fields`] visits its fields in
//! their documented order, each once, with the public name (the keyword of the Python binding, the
//! key of `to_dict`), a one-line description, the [`Rule`] that [`Settings::validate`] applies and
//! a mutable reference to the value ([`Slot`]). The defaults are the struct's `Default` (for the
//! body parameters, Table 1 "Ref."); cross-field conditions (the fault ladder's order, the SVF
//! cut-off below Nyquist, ...) are [`Settings::check`]. Every constructor of the core validates its
//! configuration, so a Rust or `no_std` user gets the same checks as Python.
//!
//! Enums with text labels ([`SeatKind`](crate::SeatKind), [`AssistSource`](crate::node::AssistSource),
//! [`Verdict`](crate::node::Verdict), ...) implement [`Labelled`]; a label that names no variant is a
//! [`LabelError`].
//!
//! Nothing here runs on the step path: the visitor is for construction, conversion and display.

use core::fmt;

use crate::estimator::EstimatorConfig;
use crate::grf::FootParams;
use crate::params::{BodyParams, ParamError};

/// An enum whose variants have stable text labels: the names of the bindings, files and logs.
pub trait Labelled: Copy + PartialEq + 'static {
    /// What the labels name, for messages ("seat", "assist source").
    const WHAT: &'static str;
    /// Every variant, in order.
    const ALL: &'static [Self];

    /// The variant's label.
    fn label(self) -> &'static str;

    /// The variant labelled `label`, `None` when no variant is.
    fn from_label(label: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.label() == label)
    }

    /// The variant labelled `label`, or the error that says which labels there are.
    fn parse(label: &str) -> Result<Self, LabelError<'_>> {
        Self::from_label(label).ok_or(LabelError {
            what: Self::WHAT,
            given: label,
            nth: nth_label::<Self>,
        })
    }
}

/// Implements [`Labelled`] for an enum from its variants and their labels, in order.
macro_rules! labelled {
    ($ty:ty, $what:literal, { $($variant:ident => $label:literal),+ $(,)? }) => {
        impl $crate::settings::Labelled for $ty {
            const WHAT: &'static str = $what;
            const ALL: &'static [Self] = &[$(Self::$variant),+];

            fn label(self) -> &'static str {
                match self {
                    $(Self::$variant => $label),+
                }
            }
        }
    };
}
pub(crate) use labelled;

fn nth_label<T: Labelled>(i: usize) -> Option<&'static str> {
    T::ALL.get(i).map(|v| v.label())
}

/// A label that names no variant.
#[derive(Clone, Copy)]
pub struct LabelError<'a> {
    /// What the labels name ("seat").
    pub what: &'static str,
    /// The label given.
    pub given: &'a str,
    nth: fn(usize) -> Option<&'static str>,
}

impl<'a> LabelError<'a> {
    /// The labels there are, in order.
    pub fn labels(&self) -> impl Iterator<Item = &'static str> {
        (0..).map_while(self.nth)
    }
}

impl fmt::Debug for LabelError<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LabelError")
            .field("what", &self.what)
            .field("given", &self.given)
            .finish()
    }
}

impl PartialEq for LabelError<'_> {
    fn eq(&self, other: &Self) -> bool {
        self.what == other.what && self.given == other.given
    }
}

impl fmt::Display for LabelError<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown {} `{}`: use ", self.what, self.given)?;
        let n = self.labels().count();
        for (i, l) in self.labels().enumerate() {
            let sep = match (i, n.saturating_sub(i)) {
                (0, _) => "",
                (_, 1) => " or ",
                _ => ", ",
            };
            write!(f, "{sep}\"{l}\"")?;
        }
        Ok(())
    }
}

#[cfg(feature = "std")]
impl std::error::Error for LabelError<'_> {}

/// A field holding a [`Labelled`] enum, seen without its type.
pub trait Choice {
    /// What the labels name.
    fn what(&self) -> &'static str;
    /// The current value's label.
    fn current(&self) -> &'static str;
    /// The `i`-th label, `None` past the last.
    fn nth(&self, i: usize) -> Option<&'static str>;
    /// Sets the value from its label.
    fn set_label<'a>(&mut self, label: &'a str) -> Result<(), LabelError<'a>>;
}

impl<T: Labelled> Choice for T {
    fn what(&self) -> &'static str {
        T::WHAT
    }
    fn current(&self) -> &'static str {
        self.label()
    }
    fn nth(&self, i: usize) -> Option<&'static str> {
        nth_label::<T>(i)
    }
    fn set_label<'a>(&mut self, label: &'a str) -> Result<(), LabelError<'a>> {
        *self = T::parse(label)?;
        Ok(())
    }
}

/// What [`Settings::validate`] requires of a number (of every entry of an array).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Anything the type holds (flags, labels, sub-configurations checked on their own).
    Any,
    /// Finite.
    Finite,
    /// Finite and > 0 (counts: >= 1).
    Positive,
    /// Finite and >= 0.
    NonNegative,
}

impl Rule {
    /// Checks `x` for the field `name`.
    pub fn check(self, name: &'static str, x: f64) -> Result<(), ParamError> {
        if self != Rule::Any && !x.is_finite() {
            return Err(ParamError::NotFinite(name));
        }
        match self {
            Rule::Positive if x <= 0.0 => Err(ParamError::NotPositive(name)),
            Rule::NonNegative if x < 0.0 => Err(ParamError::Negative(name)),
            _ => Ok(()),
        }
    }
}

/// An unsigned count field.
#[derive(Debug)]
pub enum Count<'a> {
    /// `u8`.
    U8(&'a mut u8),
    /// `u16`.
    U16(&'a mut u16),
    /// `u32`.
    U32(&'a mut u32),
}

impl Count<'_> {
    /// The value.
    pub fn get(&self) -> u64 {
        match self {
            Count::U8(v) => u64::from(**v),
            Count::U16(v) => u64::from(**v),
            Count::U32(v) => u64::from(**v),
        }
    }

    /// The largest value the field holds.
    pub fn max(&self) -> u64 {
        match self {
            Count::U8(_) => u64::from(u8::MAX),
            Count::U16(_) => u64::from(u16::MAX),
            Count::U32(_) => u64::from(u32::MAX),
        }
    }

    /// Sets the value; [`ParamError::Count`] when `x` is negative or does not fit.
    pub fn set(&mut self, name: &'static str, x: i128) -> Result<(), ParamError> {
        let err = ParamError::Count {
            name,
            max: self.max(),
        };
        match self {
            Count::U8(v) => **v = u8::try_from(x).map_err(|_| err)?,
            Count::U16(v) => **v = u16::try_from(x).map_err(|_| err)?,
            Count::U32(v) => **v = u32::try_from(x).map_err(|_| err)?,
        }
        Ok(())
    }
}

/// A mutable reference to one field's value, by kind.
pub enum Slot<'a> {
    /// A number.
    Float(&'a mut f64),
    /// A fixed-length array of numbers.
    Floats(&'a mut [f64]),
    /// A pair of numbers `(low, high)`.
    Pair(&'a mut (f64, f64)),
    /// A count.
    Count(Count<'a>),
    /// A flag.
    Flag(&'a mut bool),
    /// A labelled enum.
    Choice(&'a mut dyn Choice),
    /// The body parameters (validated on their own).
    Body(&'a mut BodyParams),
    /// The foot geometry.
    Foot(&'a mut FootParams),
    /// The estimators' configuration.
    Estimator(&'a mut EstimatorConfig),
}

/// One field of a configuration.
pub struct Field<'a> {
    /// The public name: keyword, attribute and dictionary key.
    pub name: &'static str,
    /// One line: what it is, and its unit.
    pub doc: &'static str,
    /// What [`Settings::validate`] requires of it.
    pub rule: Rule,
    /// Must be given (it has no default); only the body's masses, inertias and lengths.
    pub required: bool,
    /// The value.
    pub slot: Slot<'a>,
}

impl<'a> Field<'a> {
    /// A field with a default.
    pub fn new(name: &'static str, doc: &'static str, rule: Rule, slot: Slot<'a>) -> Self {
        Self {
            name,
            doc,
            rule,
            required: false,
            slot,
        }
    }

    /// A number.
    pub fn float(name: &'static str, doc: &'static str, rule: Rule, v: &'a mut f64) -> Self {
        Self::new(name, doc, rule, Slot::Float(v))
    }

    /// A flag.
    pub fn flag(name: &'static str, doc: &'static str, v: &'a mut bool) -> Self {
        Self::new(name, doc, Rule::Any, Slot::Flag(v))
    }

    /// A labelled enum.
    pub fn choice(name: &'static str, doc: &'static str, v: &'a mut dyn Choice) -> Self {
        Self::new(name, doc, Rule::Any, Slot::Choice(v))
    }

    /// The same field, without a default.
    pub fn required(self) -> Self {
        Self {
            required: true,
            ..self
        }
    }

    /// Checks the value against the rule (and a sub-configuration against its own checks).
    pub fn validate(&self) -> Result<(), ParamError> {
        let (name, rule) = (self.name, self.rule);
        match &self.slot {
            Slot::Float(v) => rule.check(name, **v),
            Slot::Floats(v) => v.iter().try_for_each(|x| rule.check(name, *x)),
            Slot::Pair(v) => rule.check(name, v.0).and(rule.check(name, v.1)),
            Slot::Count(c) => match (rule, c.get()) {
                (Rule::Positive, 0) => Err(ParamError::NotPositive(name)),
                _ => Ok(()),
            },
            Slot::Flag(_) | Slot::Choice(_) | Slot::Body(_) => Ok(()),
            Slot::Foot(f) => f.validate(),
            Slot::Estimator(e) => e.validate(),
        }
    }
}

/// A configuration: its fields by name, their rules and its cross-field checks.
pub trait Settings: Copy {
    /// Visits every field once, in the documented order.
    fn fields(&mut self, visit: &mut dyn FnMut(Field<'_>));

    /// The conditions between fields (beyond each field's [`Rule`]).
    fn check(&self) -> Result<(), ParamError> {
        Ok(())
    }

    /// Every field's rule, then [`Settings::check`]; the first violation.
    fn validate(&self) -> Result<(), ParamError> {
        let mut copy = *self;
        let mut result = Ok(());
        copy.fields(&mut |f| {
            if result.is_ok() {
                result = f.validate();
            }
        });
        result.and_then(|()| self.check())
    }
}
