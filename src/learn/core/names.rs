//! Choices declared once as `(value, name)` lists (`Method::ALL`, `RegKind::ALL`, ...): the
//! lookups both ways and the names alone, so parsing, printing, errors, flags and the form
//! all read the same list.

/// The value named `name`.
pub fn by_name<T: Copy>(all: &[(T, &'static str)], name: &str) -> Option<T> {
    all.iter().find(|(_, n)| *n == name).map(|(v, _)| *v)
}

/// The name of `value` (every value of a list's type is in its list).
pub fn name_of<T: Copy + PartialEq>(all: &[(T, &'static str)], value: T) -> &'static str {
    all.iter().find(|(v, _)| *v == value).map_or("", |(_, n)| n)
}

/// The names alone, in the list's order.
pub const fn names<T: Copy, const N: usize>(all: &[(T, &'static str); N]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut i = 0;
    while i < N {
        out[i] = all[i].1;
        i += 1;
    }
    out
}
