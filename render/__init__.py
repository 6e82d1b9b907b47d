"""deckmark.render"""
