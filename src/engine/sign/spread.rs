//! Spreading activity through the networks: downward from a matrix to the signs it is made
//! of, upward from a sign to the matrices that use it.

use super::{MatrixId, Network, SignId, WorldModel};

/// The result of one spreading of activity: the signs and matrices it reached, in the order
/// reached (deterministic), each once.
#[derive(Clone, Debug, Default)]
pub struct Activation {
    pub signs: Vec<SignId>,
    pub matrices: Vec<MatrixId>,
}

impl WorldModel {
    /// Activity spreading downward from matrix `m` for `depth` levels: the signs its events
    /// link to, then the matrices those links name (or, for "any matrix" links, the sign's
    /// significances), and so on.
    pub fn spread_down(&self, m: MatrixId, depth: usize) -> Activation {
        let mut act = Activation::default();
        let mut seen_s = vec![false; self.sign_count()];
        let mut seen_m = vec![false; self.matrix_count()];
        let mut frontier = vec![m];
        seen_m[m.index()] = true;
        for _ in 0..depth {
            let mut next = vec![];
            for &x in &frontier {
                for (links, _) in self.cause(x).chain(self.effect(x)) {
                    for l in links {
                        if !seen_s[l.sign.0 as usize] {
                            seen_s[l.sign.0 as usize] = true;
                            act.signs.push(l.sign);
                        }
                        let below: Vec<MatrixId> = match l.matrix {
                            Some(mm) => vec![mm],
                            None => self.sign(l.sign).matrices[Network::Significance as usize].clone(),
                        };
                        for mm in below {
                            if !seen_m[mm.index()] {
                                seen_m[mm.index()] = true;
                                act.matrices.push(mm);
                                next.push(mm);
                            }
                        }
                    }
                }
            }
            frontier = next;
        }
        act
    }

    /// Activity spreading upward from `sign` on `network` for `depth` levels: the matrices
    /// that link to it, then those that link to their signs, and so on.
    pub fn spread_up(&self, sign: SignId, network: Network, depth: usize) -> Activation {
        let mut act = Activation::default();
        let mut seen_s = vec![false; self.sign_count()];
        let mut seen_m = vec![false; self.matrix_count()];
        let mut frontier = vec![sign];
        seen_s[sign.0 as usize] = true;
        for _ in 0..depth {
            let mut next = vec![];
            for &s in &frontier {
                for &m in &self.sign(s).used_in[network as usize] {
                    if seen_m[m.index()] {
                        continue;
                    }
                    seen_m[m.index()] = true;
                    act.matrices.push(m);
                    let owner = self.matrix(m).sign;
                    if !seen_s[owner.0 as usize] {
                        seen_s[owner.0 as usize] = true;
                        act.signs.push(owner);
                        next.push(owner);
                    }
                }
            }
            frontier = next;
        }
        act
    }
}
