# The matcher's choices (rql/matcher.py), found by mutation testing (docs/mutation.md): the
# anchor's index and its conditions (a handle with a name, a type, a bound node; values of
# the wrong kind), the one-hop fast paths (anchor on either side, computed conditions,
# records and paths), trails (no edge twice), cycles, segments walked backwards, and cuts.
# Every answer here was checked by hand against graphs/matcher.yaml.
graph: matcher
cases:
- name: "a self-loop once, then the node's other in-edges (both directions)"
  program: "fetch ({handle: 'loopy'}) -[]- (v)"
  expect: ['@human', '@loopy', '@zed']
- name: the edges at a node with a self-loop, in key order
  program: "fetch ({handle: 'loopy'}) -[e]- ()"
  expect: [loopy -CanUse-> human, loopy -SimilarTo-> loopy, zed -SimilarTo-> loopy]
- name: a handle and a name that disagree match nothing
  program: "fetch (v {handle: 'mug', name: 'cup'}) -[]-> (w)"
  expect: []
- name: a handle and a name that agree
  program: "fetch (v {handle: 'mug', name: 'mug'}) -[]-> (w)"
  expect:
  - {v: '@mug', w: '@drinking'}
  - {v: '@mug', w: '@cup'}
- name: a handle of another type matches nothing
  program: "fetch (v:Object {handle: 'human'}) -[]-> (w)"
  expect: []
- name: a handle with its own type
  program: "fetch (v:Concept {handle: 'human'}) -[:CanUse]-> (w)"
  expect:
  - {v: '@human', w: '@cup'}
  - {v: '@human', w: '@kettle'}
  - {v: '@human', w: '@mug'}
- name: a bound node and a handle that disagree
  program: "map (λx → fetch (x {handle: 'cup'}) -[]-> (v)) (fetch ({handle: 'mug'}))"
  expect:
  - []
- name: a bound node and a handle that agree
  program: "map (λx → fetch (x {handle: 'mug'}) -[:HasAffordance]-> (v)) (fetch ({handle: 'mug'}))"
  expect:
  - ['@drinking']
- name: a number as the handle of a one-hop anchor
  program: 'fetch ({handle: $h}) -[]-> (v)'
  params: {h: 1}
  expect: []
- name: a number as a handle
  program: 'fetch ({handle: $h})'
  params: {h: 1}
  expect: []
- name: a number as a name
  program: 'fetch ({name: $h})'
  params: {h: 1}
  expect: []
- name: a number as a type
  program: 'fetch (v {type: $h})'
  params: {h: 1}
  expect: []
- name: a name with a number as the type
  program: "fetch (v {name: 'mug', type: $h})"
  params: {h: 1}
  expect: []
- name: a name shared by two types, with a label
  program: "fetch (v:Object {name: 'mug'})"
  expect: ['@mug']
- name: a name shared by two types, the other label, one hop
  program: "fetch (v:Concept {name: 'mug'}) -[]-> (w)"
  expect:
  - {v: '@mug.n.02', w: '@mug'}
- name: every anchor of a type, one hop each
  program: fetch (v:Object) -[]-> (w)
  expect:
  - {v: '@cup', w: '@drinking'}
  - {v: '@cup', w: '@pouring'}
  - {v: '@kettle', w: '@pouring'}
  - {v: '@mug', w: '@drinking'}
  - {v: '@mug', w: '@cup'}
- name: one hop with a condition on the other end
  program: "fetch (v:Object) -[:HasAffordance]-> (w {name: 'drinking'})"
  expect:
  - {v: '@cup', w: '@drinking'}
  - {v: '@mug', w: '@drinking'}
- name: one hop with an edge condition
  program: "fetch (v:Object) -[e {paramtype: 'pi'}]-> (w)"
  expect:
  - {v: '@cup', e: cup -HasAffordance-> drinking, w: '@drinking'}
  - {v: '@mug', e: mug -SimilarTo-> cup, w: '@cup'}
- name: one hop from a handle, the other end computed
  program: "map (λn → fetch ({handle: 'human'}) -[]-> (v {name: n})) ['cup', 'mug']"
  expect:
  - ['@cup']
  - ['@mug']
- name: one hop from a handle, the edge condition computed
  program: "map (λt → fetch ({handle: 'human'}) -[e {paramtype: t}]-> (v)) ['pi', 'q']"
  expect:
  - - {e: human -CanUse-> kettle, v: '@kettle'}
  - []
- name: one hop from a type, the edge condition computed
  program: "map (λt → fetch (v:Object) -[e {paramtype: t}]-> (w)) ['pi', 'q']"
  expect:
  - - {v: '@cup', e: cup -HasAffordance-> drinking, w: '@drinking'}
    - {v: '@mug', e: mug -SimilarTo-> cup, w: '@cup'}
  - - {v: '@kettle', e: kettle -HasAffordance-> pouring, w: '@pouring'}
- name: one hop from a handle, records
  program: "fetch (a {handle: 'human'}) -[e]-> (b)"
  expect:
  - {a: '@human', e: human -CanPerformAction-> drinking, b: '@drinking'}
  - {a: '@human', e: human -CanPerformAction-> pouring, b: '@pouring'}
  - {a: '@human', e: human -CanUse-> cup, b: '@cup'}
  - {a: '@human', e: human -CanUse-> kettle, b: '@kettle'}
  - {a: '@human', e: human -CanUse-> mug, b: '@mug'}
- name: one hop from a handle, a named path
  program: "fetch p = ({handle: 'human'}) -[:CanUse]-> (v)"
  expect:
  - p: {path: human -CanUse-> cup, belief: 0.5}
    v: '@cup'
  - p: {path: human -CanUse-> kettle, belief: 0.6}
    v: '@kettle'
  - p: {path: human -CanUse-> mug, belief: 0.9}
    v: '@mug'
- name: anchored on the right, nodes
  program: "fetch (v) -[]-> ({handle: 'cup'})"
  expect: ['@human', '@mug']
- name: anchored on the right, records
  program: "fetch (v) -[e]-> ({handle: 'cup'})"
  expect:
  - {v: '@human', e: human -CanUse-> cup}
  - {v: '@mug', e: mug -SimilarTo-> cup}
- name: anchored on the right, paths in template order
  program: "fetch p = (v) -[]-> ({handle: 'drinking'})"
  expect:
  - p: {path: human -CanPerformAction-> drinking, belief: 0.7}
    v: '@human'
  - p: {path: cup -HasAffordance-> drinking, belief: 0.9}
    v: '@cup'
  - p: {path: mug -HasAffordance-> drinking, belief: 0.5}
    v: '@mug'
- name: anchored on the right by a name, records with the path
  program: "fetch p = (v) -[e]-> (w {handle: 'drinking'})"
  expect:
  - p: {path: human -CanPerformAction-> drinking, belief: 0.7}
    v: '@human'
    e: human -CanPerformAction-> drinking
    w: '@drinking'
  - p: {path: cup -HasAffordance-> drinking, belief: 0.9}
    v: '@cup'
    e: cup -HasAffordance-> drinking
    w: '@drinking'
  - p: {path: mug -HasAffordance-> drinking, belief: 0.5}
    v: '@mug'
    e: mug -HasAffordance-> drinking
    w: '@drinking'
- name: the anchor itself once per edge
  program: "fetch (u {handle: 'human'}) -[:CanPerformAction]-> ()"
  expect: ['@human', '@human']
- name: the anchor by name once per edge
  program: "fetch (u {name: 'human'}) -[:CanPerformAction]-> ()"
  expect: ['@human', '@human']
- name: two hops never walk one edge twice
  program: "fetch (a {handle: 'human'}) -[]- (b) -[]- (c)"
  expect:
  - {a: '@human', b: '@drinking', c: '@cup'}
  - {a: '@human', b: '@drinking', c: '@mug'}
  - {a: '@human', b: '@pouring', c: '@cup'}
  - {a: '@human', b: '@pouring', c: '@kettle'}
  - {a: '@human', b: '@cup', c: '@drinking'}
  - {a: '@human', b: '@cup', c: '@pouring'}
  - {a: '@human', b: '@cup', c: '@mug'}
  - {a: '@human', b: '@kettle', c: '@pouring'}
  - {a: '@human', b: '@mug', c: '@drinking'}
  - {a: '@human', b: '@mug', c: '@mug.n.02'}
  - {a: '@human', b: '@mug', c: '@cup'}
  - {a: '@human', b: '@loopy', c: '@loopy'}
  - {a: '@human', b: '@loopy', c: '@zed'}
- name: a triangle back to the anchor
  program: "fetch (a {handle: 'human'}) -[]- (b) -[]- (c) -[]- (a)"
  expect:
  - {a: '@human', b: '@drinking', c: '@cup'}
  - {a: '@human', b: '@drinking', c: '@mug'}
  - {a: '@human', b: '@pouring', c: '@cup'}
  - {a: '@human', b: '@pouring', c: '@kettle'}
  - {a: '@human', b: '@cup', c: '@drinking'}
  - {a: '@human', b: '@cup', c: '@pouring'}
  - {a: '@human', b: '@cup', c: '@mug'}
  - {a: '@human', b: '@kettle', c: '@pouring'}
  - {a: '@human', b: '@mug', c: '@drinking'}
  - {a: '@human', b: '@mug', c: '@cup'}
- name: a cycle needs two different edges
  program: fetch (a) -[:SimilarTo]- (b) -[:SimilarTo]- (a)
  expect: []
- name: a self-loop with a repeated variable
  program: fetch (a) -[:SimilarTo]-> (a)
  expect: ['@loopy']
- name: a bound node anchors each inner fetch
  program: map (λx → fetch (x) -[:HasAffordance]-> (v)) (fetch (:Object))
  expect:
  - ['@drinking', '@pouring']
  - ['@pouring']
  - ['@drinking']
- name: labels on both ends
  program: fetch (v:Object) -[]- (w:Activity)
  expect:
  - {v: '@cup', w: '@drinking'}
  - {v: '@cup', w: '@pouring'}
  - {v: '@kettle', w: '@pouring'}
  - {v: '@mug', w: '@drinking'}
- name: segments walked backwards come in template order
  program: "fetch (v) -[s*1..2]-> ({handle: 'cup'})"
  expect:
  - v: '@human'
    s: {path: human -CanUse-> cup, belief: 0.5}
  - v: '@loopy'
    s: {path: loopy -CanUse-> human -CanUse-> cup, belief: 0.25}
  - v: '@mug'
    s: {path: mug -SimilarTo-> cup, belief: 0.8}
  - v: '@human'
    s: {path: human -CanUse-> mug -SimilarTo-> cup, belief: 0.72}
  - v: '@mug.n.02'
    s: {path: mug.n.02 -IsTypeOf-> mug -SimilarTo-> cup, belief: 0.4}
- name: segments of a backward edge
  program: "fetch (v) <-[s*1..2]- ({handle: 'human'})"
  expect:
  - v: '@drinking'
    s: {path: drinking <-CanPerformAction- human, belief: 0.7}
  - v: '@pouring'
    s: {path: pouring <-CanPerformAction- human, belief: 0.4}
  - v: '@cup'
    s: {path: cup <-CanUse- human, belief: 0.5}
  - v: '@drinking'
    s: {path: drinking <-HasAffordance- cup <-CanUse- human, belief: 0.45}
  - v: '@pouring'
    s: {path: pouring <-HasAffordance- cup <-CanUse- human, belief: 0.3}
  - v: '@kettle'
    s: {path: kettle <-CanUse- human, belief: 0.6}
  - v: '@pouring'
    s: {path: pouring <-HasAffordance- kettle <-CanUse- human, belief: 0.36}
  - v: '@mug'
    s: {path: mug <-CanUse- human, belief: 0.9}
  - v: '@drinking'
    s: {path: drinking <-HasAffordance- mug <-CanUse- human, belief: 0.45}
  - v: '@cup'
    s: {path: cup <-SimilarTo- mug <-CanUse- human, belief: 0.72}
- name: a segment of two or three hops to a named end
  program: "fetch ({handle: 'human'}) -[s*2..3]-> (v {name: 'pouring'})"
  expect:
  - s: {path: human -CanUse-> cup -HasAffordance-> pouring, belief: 0.3}
    v: '@pouring'
  - s: {path: human -CanUse-> kettle -HasAffordance-> pouring, belief: 0.36}
    v: '@pouring'
  - s: {path: human -CanUse-> mug -SimilarTo-> cup -HasAffordance-> pouring, belief: 0.432}
    v: '@pouring'
- name: every edge of a segment meets the edge condition
  program: "fetch ({handle: 'human'}) -[s*1..2 {paramtype: 'pi'}]-> (v)"
  expect:
  - s: {path: human -CanUse-> kettle, belief: 0.6}
    v: '@kettle'
- name: a segment back to the anchor is the self-loop
  program: "fetch (a {handle: 'loopy'}) -[s*1..2]-> (a)"
  expect:
  - a: '@loopy'
    s: {path: loopy -SimilarTo-> loopy, belief: 0.5}
- name: a fixed hop then a zero-or-one-hop segment
  program: "fetch (a {handle: 'human'}) -[:CanUse]-> (b) -[s*0..1]-> (c {name: 'cup'})"
  expect:
  - a: '@human'
    b: '@cup'
    s: {path: cup, belief: 1.0}
    c: '@cup'
  - a: '@human'
    b: '@mug'
    s: {path: mug -SimilarTo-> cup, belief: 0.8}
    c: '@cup'
- name: two edges at a node come in key order, not as written
  program: "fetch ({handle: 'human'}) -[:CanPerformAction]-> (v)"
  expect: ['@drinking', '@pouring']
- name: a triangle whose closing edge is not the first at its node
  program: "fetch (a {handle: 'drinking'}) <-[:HasAffordance]- (b) -[]- (c) -[]- (a)"
  expect:
  - {a: '@drinking', b: '@cup', c: '@human'}
  - {a: '@drinking', b: '@cup', c: '@mug'}
  - {a: '@drinking', b: '@mug', c: '@human'}
  - {a: '@drinking', b: '@mug', c: '@cup'}
- name: a second step with an edge condition the first edge fails
  program: "fetch (a {handle: 'human'}) -[:CanUse]-> (b) -[e {paramtype: 'pi'}]-> (c)"
  expect:
  - {a: '@human', b: '@cup', e: cup -HasAffordance-> drinking, c: '@drinking'}
  - {a: '@human', b: '@mug', e: mug -SimilarTo-> cup, c: '@cup'}
- name: a second step with a node condition the first edge fails
  program: "fetch (a {handle: 'human'}) -[:CanUse]-> (b) -[]-> (c {name: 'pouring'})"
  expect:
  - {a: '@human', b: '@cup', c: '@pouring'}
  - {a: '@human', b: '@kettle', c: '@pouring'}
- name: one hop from a handle, the other end given as a parameter
  program: "fetch ({handle: 'human'}) -[]-> (v {name: $n})"
  params: {n: cup}
  expect: ['@cup']
- name: one hop from a handle, the edge condition given as a parameter
  program: "fetch ({handle: 'human'}) -[e {paramtype: $t}]-> (v)"
  params: {t: pi}
  expect:
  - {e: human -CanUse-> kettle, v: '@kettle'}
- name: paths anchored on the right, without variables
  program: "fetch () -[]-> ({handle: 'drinking'})"
  expect:
  - {path: human -CanPerformAction-> drinking, belief: 0.7}
  - {path: cup -HasAffordance-> drinking, belief: 0.9}
  - {path: mug -HasAffordance-> drinking, belief: 0.5}
- name: a handle with two more conditions
  program: "fetch (v {handle: 'cup', name: 'cup', color: 'red'})"
  expect: ['@cup']
- name: two-hop paths without variables carry both edges
  program: "fetch ({handle: 'human'}) -[:CanUse]-> () -[:HasAffordance]-> ()"
  expect:
  - {path: human -CanUse-> cup -HasAffordance-> drinking, belief: 0.45}
  - {path: human -CanUse-> cup -HasAffordance-> pouring, belief: 0.3}
  - {path: human -CanUse-> kettle -HasAffordance-> pouring, belief: 0.36}
  - {path: human -CanUse-> mug -HasAffordance-> drinking, belief: 0.45}
- name: a cut scan with a step walks on until a node matches
  program: fetch (v) -[:IsTypeOf]-> (w)
  limits: {limit: 1}
  expect:
  - {v: '@mug.n.02', w: '@mug'}
- name: a cut scan with a condition still sees there is more
  program: "fetch (v {color: 'red'})"
  limits: {limit: 1}
  expect: ['@cup']
  truncated: true
  reason: result limit of 1 values reached
- name: two steps from a scan under a small fetch cap walk on until a node matches
  program: fetch (v) -[:IsTypeOf]-> (w) -[:HasAffordance]-> (x)
  limits: {limit: 1, max_limit: 2}
  expect:
  - {v: '@mug.n.02', w: '@mug', x: '@drinking'}
- name: a cut of one-hop matches across anchors
  program: fetch (v:Object) -[]-> (w)
  limits: {limit: 3}
  expect:
  - {v: '@cup', w: '@drinking'}
  - {v: '@cup', w: '@pouring'}
  - {v: '@kettle', w: '@pouring'}
  truncated: true
  reason: result limit of 3 values reached
- name: a cut of two-hop matches
  program: "fetch (a {handle: 'human'}) -[]- (b) -[]- (c)"
  limits: {limit: 3}
  expect:
  - {a: '@human', b: '@drinking', c: '@cup'}
  - {a: '@human', b: '@drinking', c: '@mug'}
  - {a: '@human', b: '@pouring', c: '@cup'}
  truncated: true
  reason: result limit of 3 values reached
- name: a cut of segments
  program: "fetch ({handle: 'human'}) -[s*1..2]-> (v)"
  limits: {limit: 3}
  expect:
  - s: {path: human -CanPerformAction-> drinking, belief: 0.7}
    v: '@drinking'
  - s: {path: human -CanPerformAction-> pouring, belief: 0.4}
    v: '@pouring'
  - s: {path: human -CanUse-> cup, belief: 0.5}
    v: '@cup'
  truncated: true
  reason: result limit of 3 values reached
- name: a cut at zero of one hop from a handle
  program: "fetch ({handle: 'human'}) -[]-> (v)"
  limits: {limit: 0}
  expect: []
  truncated: true
  reason: result limit of 0 values reached
