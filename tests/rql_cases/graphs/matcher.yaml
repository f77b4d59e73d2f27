# For the matcher's choices (tests/rql_cases/matcher.yaml): a name shared by two types, props
# equal by Python's == (1, 1.0, True), a hub with edges in and out, a self-loop with other
# edges at the same node, parallel routes of different lengths, edges written out of key order.
nodes:
  - [human, human, Concept, 0.9]
  - {handle: cup, name: cup, type: Object, belief: 0.8, props: {color: red, n: 1}}
  - {handle: mug, name: mug, type: Object, belief: 0.6, props: {color: blue, n: 0}}
  - {handle: mug.n.02, name: mug, type: Concept, belief: 0.5, props: {n: 1.0}}
  - {handle: kettle, name: kettle, type: Object, belief: 0.7, props: {color: red, n: true}}
  - [drinking, drinking, Activity, 0.9]
  - [pouring, pouring, Activity, 0.4]
  - [loopy, loopy, Concept, 0.5]
  - [zed, zed, Concept, 0.5]
edges:
  - {src: human, type: CanUse, dst: mug, belief: 0.9}
  - {src: human, type: CanUse, dst: cup, belief: 0.5}
  - {src: human, type: CanUse, dst: kettle, belief: 0.6, props: {paramtype: pi}}
  - {src: mug, type: SimilarTo, dst: cup, belief: 0.8, props: {paramtype: pi}}
  - {src: human, type: CanPerformAction, dst: pouring, belief: 0.4}
  - {src: human, type: CanPerformAction, dst: drinking, belief: 0.7}
  - {src: cup, type: HasAffordance, dst: drinking, belief: 0.9, props: {paramtype: pi}}
  - {src: cup, type: HasAffordance, dst: pouring, belief: 0.6}
  - {src: kettle, type: HasAffordance, dst: pouring, belief: 0.6, props: {paramtype: q}}
  - {src: mug, type: HasAffordance, dst: drinking, belief: 0.5}
  - {src: mug.n.02, type: IsTypeOf, dst: mug, belief: 0.5}
  - {src: loopy, type: SimilarTo, dst: loopy, belief: 0.5}
  - {src: zed, type: SimilarTo, dst: loopy, belief: 0.5}
  - {src: loopy, type: CanUse, dst: human, belief: 0.5}
