"""The paper's reproductions (beside the API, not part of it): Fig. 2 (:mod:`.fig2`) and Table I
(:mod:`.table1`)."""
