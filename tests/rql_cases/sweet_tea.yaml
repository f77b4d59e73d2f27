# Figure 6.1: the robot is asked "Bring me sweet tea from the kitchen" and asks RoboBrain
# where sweet tea is kept, what it looks like, how to grasp its bottle and how to pour.
graph: sweet_tea
cases:
  - name: where sweet tea is kept
    program: "fetch ({name: 'sweet tea'}) -> ['HasLocation'] -> (place)"
    expect: ['@refrigerator', '@table']
  - name: most likely place first
    program: |
      places := fetch ({name: 'sweet tea'})-[k:HasLocation]->(place)
      map (λr → r.place.name) (sort_by (λr → -r.k.belief) places)
    ordered: true
    expect: [refrigerator, table]
  - name: places in the kitchen (bound node anchors the inner fetch)
    program: |
      places := fetch ({name: 'sweet tea'}) -> ['HasLocation'] -> (p)
      in_kitchen p := count (fetch (p) -> ['HasLocation'] -> ({name: 'kitchen'})) > 0
      filter in_kitchen places
    expect: ['@refrigerator', '@table']
  - name: what to look for at each place
    program: |
      places := fetch ({name: 'sweet tea'}) -> ['HasLocation'] -> (p)
      map (λp → [p.name, map handle (fetch (p) -> ['HasAppearance'] -> (i))]) places
    expect: [[refrigerator, [img_fridge]], [table, [img_table]]]
  - name: how to grasp the bottle (two hops, a record per match)
    program: "fetch ({name: 'sweet tea'}) -> ['HasPart'] -> (b) -> ['HasAffordance'] -> (a) -> ['UsesFeature'] -> (f)"
    expect: [{b: '@bottle', a: '@grasping', f: '@grasp_feature'}]
  - name: keep the opened bottle upright
    program: "map name (fetch ({name: 'bottle'}) -> ['HasAttribute'] -> (x))"
    expect: [kept upright]
  - name: pouring trajectory preferences
    program: |
      pour := fetch ({name: 'sweet tea'}) -> ['CanBeObjectOf'] -> (:Activity) -> ['HasTrajectory'] -> (t)
      map (λt → [t.speed, t.tilt_deg]) pour
    expect: [[slow, 35]]
  - name: the whole plan in one program
    program: |
      # Bring me sweet tea from the kitchen
      tea := 'sweet tea'
      places := fetch ({name: tea}) -> ['HasLocation'] -> (p)
      in_kitchen p := count (fetch (p) -> ['HasLocation'] -> ({name: 'kitchen'})) > 0
      grasp := fetch ({name: tea}) -[:HasPart]-> (:Object) -[:HasAffordance]-> (a)
      pour := fetch ({name: tea}) -[:CanBeObjectOf]-> () -[:HasTrajectory]-> (t)
      [map name (sort_by 'name' (filter in_kitchen places)), map name grasp, map (λt → t.speed) pour]
    expect: [[refrigerator, table], [grasping], [slow]]
    ordered: true
  - name: it is a beverage (type hierarchy)
    program: "map name (fetch ({name: 'sweet tea'}) -[:IsTypeOf*1..3]-> (x))"
    expect: [beverage]
  - name: media of its image
    program: "map (λi → i.media) (fetch ({handle: 'sweet_tea'}) -> ['HasAppearance'] -> (i:Image))"
    expect: [[sha256-1a2b]]
  - name: nothing in the garage
    program: "fetch ({name: 'sweet tea'}) -> ['HasLocation'] -> ({name: 'garage'})"
    expect: []
