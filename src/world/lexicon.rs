//! A fixed, "pretrained" word-embedding table: the stand-in for the text encoder a real VLN
//! policy brings from pretraining on web text.
//!
//! Why it exists: the language shift of val-unseen (synonyms such as "washroom" that never
//! occur in training instructions) must be learnable from experience, not noise. A real
//! pretrained encoder places "washroom" near "bathroom"; so does this table. Every word gets a
//! deterministic unit vector derived from a hash of its spelling alone (so the table does not
//! depend on the world seed, the way a pretrained encoder does not depend on the building);
//! a shift synonym instead gets `normalize(v(canonical) + d · u(word))` with `u` a unit vector
//! of its own, so its cosine similarity to its canonical word is about `1 / sqrt(1 + d²)`.
//! `d` is [`LanguageShift::synonym_distance`](super::synth::LanguageShift).

use std::sync::Arc;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::wordnet::WordNet;

/// Dimension of the word vectors.
pub const EMBED_DIM: usize = 32;

/// Canonical words of the training language and the synonyms that appear only in
/// val-unseen instructions. The generator never emits a synonym outside val-unseen.
pub const SHIFT_SYNONYMS: &[(&str, &[&str])] = &[
    ("bathroom", &["washroom", "restroom"]),
    ("bedroom", &["bedchamber"]),
    ("kitchen", &["kitchenette"]),
    ("living", &["lounge"]),
    ("dining", &["supper"]),
    ("office", &["study"]),
    ("laundry", &["utility"]),
    ("gym", &["workout"]),
    ("library", &["reading"]),
    ("closet", &["storeroom"]),
    ("hallway", &["corridor", "hall"]),
    ("stairs", &["staircase", "steps"]),
    ("sofa", &["couch", "settee"]),
    ("armchair", &["recliner"]),
    ("tv", &["television"]),
    ("fridge", &["refrigerator"]),
    ("stove", &["cooker"]),
    ("sink", &["basin"]),
    ("painting", &["picture", "artwork"]),
    ("rug", &["carpet"]),
    ("plant", &["houseplant"]),
    ("lamp", &["light"]),
    ("bookshelf", &["bookcase"]),
    ("bathtub", &["tub"]),
    ("toilet", &["loo"]),
    ("walk", &["stroll"]),
    ("go", &["head", "proceed"]),
    ("turn", &["bear"]),
    ("enter", &["reach"]),
    ("exit", &["leave"]),
    ("stop", &["halt", "wait"]),
    ("past", &["alongside"]),
    ("large", &["big"]),
    ("small", &["little", "tiny"]),
    ("round", &["circular"]),
    ("grey", &["gray"]),
    ("purple", &["violet"]),
    ("clean", &["scrub"]),
    ("wipe", &["polish"]),
    ("inspect", &["examine"]),
    ("straight", &["forward"]),
    ("continue", &["keep"]),
    ("floor", &["level", "storey"]),
];

/// The embedding table. Cheap to clone; vectors are computed on demand (callers cache the
/// rows of their own vocabulary).
///
/// Real scans also carry WordNet (when its files are found), which the graph policy's
/// word-to-object matches read through [`Lexicon::relatedness`]; the word vectors themselves
/// stay the hash table above, so the local policy reads exactly what it always has.
/// A word as a [`Lexicon`] relates it ([`Lexicon::concept`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Concept {
    WordNet(super::wordnet::Concept),
    Vector(String, [f32; EMBED_DIM]),
}

#[derive(Debug, Clone)]
pub struct Lexicon {
    synonym_distance: f32,
    wordnet: Option<Arc<WordNet>>,
}

impl PartialEq for Lexicon {
    fn eq(&self, other: &Self) -> bool {
        self.synonym_distance == other.synonym_distance
            && self.wordnet.as_ref().map(|w| &w.dir) == other.wordnet.as_ref().map(|w| &w.dir)
    }
}

fn fnv1a(word: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in word.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// A deterministic unit vector for `key` (Gaussian direction by Box–Muller).
fn unit_vector(key: &str, salt: u64) -> [f32; EMBED_DIM] {
    let mut rng = ChaCha8Rng::seed_from_u64(fnv1a(key) ^ salt);
    let mut v = [0f64; EMBED_DIM];
    for pair in v.chunks_mut(2) {
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random::<f64>();
        let r = (-2.0 * u1.ln()).sqrt();
        let t = std::f64::consts::TAU * u2;
        pair[0] = r * t.cos();
        if pair.len() > 1 {
            pair[1] = r * t.sin();
        }
    }
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    std::array::from_fn(|i| (v[i] / norm) as f32)
}

const BASE_SALT: u64 = 0x5eed_1e71_c0de_0001;
const SYNONYM_SALT: u64 = 0x5eed_1e71_c0de_0002;

impl Lexicon {
    /// # Panics
    /// If `synonym_distance` is negative or not finite (validated by the world config).
    #[track_caller]
    pub fn new(synonym_distance: f32) -> Self {
        assert!(synonym_distance.is_finite() && synonym_distance >= 0.0);
        Lexicon {
            synonym_distance,
            wordnet: None,
        }
    }

    /// The same table, with WordNet for [`Lexicon::relatedness`].
    pub fn with_wordnet(mut self, wordnet: Arc<WordNet>) -> Self {
        self.wordnet = Some(wordnet);
        self
    }

    pub fn wordnet(&self) -> Option<&WordNet> {
        self.wordnet.as_deref()
    }

    /// How well word `a` names what word `b` names, in [0, 1]: WordNet's graded score
    /// ([`WordNet::relatedness`]) when the world has it; otherwise what the word vectors
    /// say, `max(0, 2 cos − 1)` (1 for the same word, about 0.8 for a synthetic synonym at
    /// distance 0.5, nothing for unrelated words, whose cosine is near 0).
    pub fn relatedness(&self, a: &str, b: &str) -> f32 {
        if a == b {
            return 1.0;
        }
        match &self.wordnet {
            Some(wn) => wn.relatedness(a, b),
            None => (2.0 * cosine(&self.embed(a), &self.embed(b)) - 1.0).max(0.0),
        }
    }

    /// `word` worked out once for [`Lexicon::related`]: what [`Lexicon::relatedness`] reads
    /// of it, so that comparing many pairs looks nothing up twice.
    pub fn concept(&self, word: &str) -> Concept {
        match &self.wordnet {
            Some(wn) => Concept::WordNet(wn.concept(word)),
            None => Concept::Vector(word.to_string(), self.embed(word)),
        }
    }

    /// [`Lexicon::relatedness`] of two concepts of this lexicon (the same number).
    pub fn related(a: &Concept, b: &Concept) -> f32 {
        match (a, b) {
            (Concept::WordNet(x), Concept::WordNet(y)) => WordNet::concept_relatedness(x, y),
            (Concept::Vector(x, u), Concept::Vector(y, v)) => {
                if x == y {
                    1.0
                } else {
                    (2.0 * cosine(u, v) - 1.0).max(0.0)
                }
            }
            _ => 0.0,
        }
    }

    pub fn synonym_distance(&self) -> f32 {
        self.synonym_distance
    }

    /// The training word a shift synonym stands for.
    pub fn canonical(word: &str) -> Option<&'static str> {
        SHIFT_SYNONYMS
            .iter()
            .find(|(_, syns)| syns.contains(&word))
            .map(|(c, _)| *c)
    }

    /// The synonyms val-unseen may use instead of `word`.
    pub fn synonyms(word: &str) -> &'static [&'static str] {
        SHIFT_SYNONYMS
            .iter()
            .find(|(c, _)| *c == word)
            .map(|(_, s)| *s)
            .unwrap_or(&[])
    }

    /// The embedding of a (lower-case) word.
    pub fn embed(&self, word: &str) -> [f32; EMBED_DIM] {
        match Self::canonical(word) {
            None => unit_vector(word, BASE_SALT),
            Some(canonical) => {
                let base = unit_vector(canonical, BASE_SALT);
                let noise = unit_vector(word, SYNONYM_SALT);
                let d = self.synonym_distance;
                let v: [f32; EMBED_DIM] = std::array::from_fn(|i| base[i] + d * noise[i]);
                let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
                std::array::from_fn(|i| v[i] / norm)
            }
        }
    }
}

/// Cosine similarity of two unit vectors.
pub fn cosine(a: &[f32; EMBED_DIM], b: &[f32; EMBED_DIM]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synonyms_sit_near_their_canonical_word_and_far_from_others() {
        let lex = Lexicon::new(0.5);
        let bath = lex.embed("bathroom");
        let wash = lex.embed("washroom");
        let kitchen = lex.embed("kitchen");
        assert!(cosine(&bath, &wash) > 0.75, "{}", cosine(&bath, &wash));
        assert!(cosine(&kitchen, &wash) < 0.6);
        // The distance is adjustable: far synonyms are as good as unknown words.
        let far = Lexicon::new(8.0);
        assert!(cosine(&far.embed("bathroom"), &far.embed("washroom")) < 0.4);
    }

    #[test]
    fn embeddings_are_deterministic_unit_vectors() {
        let lex = Lexicon::new(0.5);
        assert_eq!(lex.embed("sofa"), lex.embed("sofa"));
        let n: f32 = lex.embed("couch").iter().map(|x| x * x).sum();
        assert!((n - 1.0).abs() < 1e-5);
    }

    #[test]
    fn no_synonym_is_also_a_canonical_word() {
        for (c, syns) in SHIFT_SYNONYMS {
            for s in *syns {
                assert!(Lexicon::synonyms(s).is_empty(), "{s} is both");
                assert_ne!(s, c);
            }
        }
    }
}
